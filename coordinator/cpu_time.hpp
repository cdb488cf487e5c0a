// CPU time of the coupling's own threads, for summary.json (coordinator_cpu_seconds,
// messaging_cpu_seconds): the coordinator's loop thread, and the ZeroMQ background threads that
// move the messages of the ipc and tcp transports in every process of the run. They run beside
// the servers' compute, so on a machine with few cores their CPU time is taken from the solvers
// even when it is not on the critical path (coupling_seconds counts only that path).
// Linux only (/proc); elsewhere both read 0.
#pragma once

#include <sys/types.h>

#include <vector>

namespace coord {

// CPU seconds the calling thread has used so far.
double calling_thread_cpu_seconds() noexcept;

// This process and every process in the trees rooted at `roots` (the servers the coordinator
// started, and what they started: a shell's child), from /proc.
std::vector<pid_t> process_trees(const std::vector<pid_t>& roots) noexcept;

// CPU seconds used so far by the ZeroMQ background threads (named "ZMQbg/...") of `processes`,
// from each thread's scheduler statistics (ns). Threads that have ended are not counted: read it
// while the servers run. Nothing here throws: what cannot be read is not counted.
double messaging_cpu_seconds(const std::vector<pid_t>& processes) noexcept;

}  // namespace coord
