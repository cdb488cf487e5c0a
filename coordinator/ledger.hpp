// Where a run's time went (summary.json, checkpoints): the servers' compute as they report it,
// the waits inside the requests, the output, and the CPU time of the coordinator's thread and of
// the messaging threads. The loop and the output report to it; nothing else keeps time.
#pragma once

#include <sys/types.h>

#include <chrono>
#include <utility>
#include <vector>

#include "checkpoint.pb.h"

namespace coord {

class TimeLedger {
 public:
  using Clock = std::chrono::steady_clock;

  TimeLedger() : t_start_(Clock::now()) {}

  // The coupling loop begins (the servers' process trees are the run's messaging processes) and
  // ends (its wall time stops; the servers' shutdown is not part of the run's speed).
  void begin_loop(const std::vector<pid_t>& server_pids);
  void end_loop();
  // The loop's CPU share up to now is folded in (a run that ended inside its loop).
  void close_loop_cpu();
  double wall_seconds() const;

  // Output time (frames, checkpoints: the requests for the servers' data and the writing) is
  // output, not coupling: an OutputSection counts its lifetime there.
  class OutputSection {
   public:
    explicit OutputSection(TimeLedger& l);
    ~OutputSection();
    OutputSection(const OutputSection&) = delete;
    OutputSection& operator=(const OutputSection&) = delete;

   private:
    TimeLedger& l_;
    Clock::time_point t0_;
    double cpu0_, messaging0_;
  };
  OutputSection output_section() { return OutputSection(*this); }

  // The servers' figures, as the loop receives them.
  double fluid_seconds = 0, dem_seconds = 0, output_seconds = 0;
  double fluid_wait = 0, dem_wait = 0;  // wall time inside the advance requests
  double fluid_request_compute = 0;     // the fluid's compute inside them (not its deferred sweeps)
  // DEM compute that could run during the fluid's sweep (an upper bound: the hop to the DEM
  // comes first, and on few cores the two share them).
  double dem_overlapped = 0;
  double link_codec = 0;  // the fluid server's codec time on the direct path

  // Coordinator and messaging CPU of the coupling (output excluded), the running loop's included.
  std::pair<double, double> coupling_cpu_now() const noexcept;
  // The same, as folded in by end_loop() or close_loop_cpu().
  double coordinator_cpu() const { return coordinator_cpu_; }
  double messaging_cpu() const { return messaging_cpu_; }

  void save(lbmdem::checkpoint::CoordinatorState& co) const;
  void restore(const lbmdem::checkpoint::CoordinatorState& co);

 private:
  Clock::time_point t_start_, t_loop_end_;
  bool loop_ended_ = false;
  double wall_offset_ = 0;  // wall time of the run before it was resumed
  double coordinator_cpu_ = 0, messaging_cpu_ = 0, output_cpu_ = 0, output_messaging_ = 0;
  double loop_cpu_start_ = -1, loop_messaging_start_ = 0, loop_output_start_ = 0, loop_output_messaging_start_ = 0;
  std::vector<pid_t> run_processes_;  // this process and the servers' process trees (cpu_time.hpp)
};

}  // namespace coord
