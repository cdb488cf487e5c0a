// Starting, watching and ending the server processes (or threads, for --transport inproc).
#pragma once

#include <cstdint>
#include <sys/types.h>

#include <atomic>
#include <chrono>
#include <functional>
#include <memory>
#include <string>
#include <thread>
#include <vector>

namespace coord {

// A child process started with fork/exec, in a process group of its own. The child gets
// PR_SET_PDEATHSIG (SIGTERM), so it ends when the coordinator dies, even by kill -9 (what a
// wrapper command starts in turn does not; it is ended with the group when the run ends).
class ChildProcess {
 public:
  // argv[0] is the program (a path); `shell` runs `command` through /bin/sh -c.
  // slice_ns: the child's time slice (set_time_slice; 0 = the default).
  static std::unique_ptr<ChildProcess> spawn(const std::string& name, const std::vector<std::string>& argv,
                                             std::uint64_t slice_ns = 0);
  static std::unique_ptr<ChildProcess> shell(const std::string& name, const std::string& command,
                                             std::uint64_t slice_ns = 0);
  ~ChildProcess();

  pid_t pid() const { return pid_; }
  const std::string& name() const { return name_; }
  // Non-blocking: empty while running, else how it ended ("exited with code 1", "killed by signal 9").
  std::string ended();
  // SIGTERM to its process group, wait up to `grace`, then SIGKILL; always reaps; then
  // end_group(). Idempotent.
  void terminate(std::chrono::milliseconds grace = std::chrono::milliseconds(2000));
  // Ends what is left of its process group once it has exited itself (the processes a wrapper
  // command such as `sh -c 'server ...; true'` started): SIGTERM, up to 1 s, then SIGKILL.
  void end_group();
  // Waits up to `timeout` for a voluntary exit; true if it exited.
  bool wait_exit(std::chrono::milliseconds timeout);

 private:
  ChildProcess(std::string name, pid_t pid) : name_(std::move(name)), pid_(pid) {}
  std::string name_;
  pid_t pid_ = -1;
  bool reaped_ = false;
  bool group_ended_ = false;
  int status_ = 0;
};

// A server library running on a thread of this process (inproc transport).
class ServerThread {
 public:
  ServerThread(std::string name, std::function<void()> body);
  ~ServerThread();
  const std::string& name() const { return name_; }
  // Empty while running normally, else the error that ended it early.
  std::string failed() const;
  void join();
  // Waits up to `timeout` for the thread to end, then detaches it (a hung server must not hang
  // the coordinator; it dies with the process).
  void join_for(std::chrono::milliseconds timeout);

 private:
  std::string name_;
  struct State {
    std::atomic<bool> done{false};
    std::string error;  // written before done is set
  };
  std::thread thread_;
  std::shared_ptr<State> state_ = std::make_shared<State>();  // outlives a detached thread
};

// Directory of the running executable (to find fluid_server and dem_server beside coordinator).
std::string executable_dir();

// OpenMP threads that spin while idle take the cores of the other servers and the coordinator
// (2.7x slower coupled steps measured). libgomp reads OMP_WAIT_POLICY when it is loaded, before
// main(), so a process that will run OpenMP in-process (inproc servers) sets it and re-executes
// itself once (unless the user set it). Child servers get it from spawn().
void ensure_passive_openmp(char** argv);

// Time slices (Linux 6.12 and later, EEVDF): a thread may ask for a slice shorter than the
// default (100 us .. 100 ms); with PREEMPT_SHORT a waking thread with a shorter slice preempts a
// running one with a longer slice instead of waiting for that slice to end. The coordinator and
// the DEM server run in short bursts between long fluid sweeps, on fewer free cores than
// runnable threads here (2 cores, 2 fluid threads): with the default slices their wake-ups
// waited up to a slice for a core, so the next positions often reached the fluid after its
// sweep had ended (bench/RESULTS.md). The coordinator asks for kShortSliceNs for itself and for
// the DEM servers it starts (a DEM server it connects to keeps its own); the fluid server keeps
// the default. Threads started later inherit a thread's slice (exec keeps it too).
inline constexpr std::uint64_t kShortSliceNs = 100'000;
// Sets the calling thread's slice (0: the default), keeping its policy, nice value and
// reset-on-fork flag. False where the kernel does not offer slices (then nothing changes), for a
// thread outside the fair policies (SCHED_OTHER, SCHED_BATCH; left as it is), and for ns > 0
// when LBMDEM_SHORT_SLICE=0 is set in the environment.
bool set_time_slice(std::uint64_t ns);

// The set-up of a process that runs the coordinator's loop (coordinator's main, bench_coupling):
// ensure_passive_openmp, then a kShortSliceNs slice for it and the threads it starts later (its
// ZeroMQ I/O threads, the inproc DEM server; the inproc fluid server resets its own).
void prepare_coordinator_process(char** argv);

// A run's private directory for its ipc:// sockets: $TMPDIR (or /tmp)/lbmdem-<pid>-<n>, made on
// the first endpoint() and removed with its contents when the object goes, however the run
// ended. Directories left by coordinators that no longer run (killed by SIGKILL) are removed
// when a new one is made.
class SocketDir {
 public:
  SocketDir() = default;
  ~SocketDir();
  SocketDir(const SocketDir&) = delete;
  SocketDir& operator=(const SocketDir&) = delete;
  // ipc://<dir>/<tag>; throws std::runtime_error when the directory cannot be made.
  std::string endpoint(const std::string& tag);
  const std::string& path() const { return path_; }

 private:
  std::string path_;  // empty until the first endpoint()
};

// A tcp:// endpoint on the loopback interface at a port the kernel reports free (bound to port
// 0 and released; another process could take it in between, then the server's bind fails and
// the run stops with exit 3 naming it).
std::string loopback_tcp_endpoint();

}  // namespace coord
