#include "ledger.hpp"

#include <tuple>

#include "cpu_time.hpp"

namespace coord {

void TimeLedger::begin_loop(const std::vector<pid_t>& server_pids) {
  t_start_ = Clock::now();
  run_processes_ = process_trees(server_pids);
  loop_cpu_start_ = calling_thread_cpu_seconds();
  loop_messaging_start_ = messaging_cpu_seconds(run_processes_);
  loop_output_start_ = output_cpu_;
  loop_output_messaging_start_ = output_messaging_;
}

void TimeLedger::end_loop() {
  t_loop_end_ = Clock::now();
  loop_ended_ = true;
  close_loop_cpu();  // while the servers still run
}

void TimeLedger::close_loop_cpu() {
  if (loop_cpu_start_ < 0) return;
  std::tie(coordinator_cpu_, messaging_cpu_) = coupling_cpu_now();
  loop_cpu_start_ = -1;
}

double TimeLedger::wall_seconds() const {
  const Clock::time_point end = loop_ended_ ? t_loop_end_ : Clock::now();
  return std::chrono::duration<double>(end - t_start_).count() + wall_offset_;
}

TimeLedger::OutputSection::OutputSection(TimeLedger& l)
    : l_(l),
      t0_(Clock::now()),
      cpu0_(calling_thread_cpu_seconds()),
      messaging0_(messaging_cpu_seconds(l.run_processes_)) {}

TimeLedger::OutputSection::~OutputSection() {
  l_.output_seconds += std::chrono::duration<double>(Clock::now() - t0_).count();
  l_.output_cpu_ += calling_thread_cpu_seconds() - cpu0_;
  l_.output_messaging_ += messaging_cpu_seconds(l_.run_processes_) - messaging0_;
}

std::pair<double, double> TimeLedger::coupling_cpu_now() const noexcept {
  if (loop_cpu_start_ < 0) return {coordinator_cpu_, messaging_cpu_};
  return {coordinator_cpu_ + calling_thread_cpu_seconds() - loop_cpu_start_ - (output_cpu_ - loop_output_start_),
          messaging_cpu_ + messaging_cpu_seconds(run_processes_) - loop_messaging_start_ -
              (output_messaging_ - loop_output_messaging_start_)};
}

void TimeLedger::save(lbmdem::checkpoint::CoordinatorState& co) const {
  co.set_fluid_seconds(fluid_seconds);
  co.set_dem_seconds(dem_seconds);
  co.set_dem_overlapped_seconds(dem_overlapped);
  const auto [coordinator_cpu, messaging_cpu] = coupling_cpu_now();
  co.set_coordinator_cpu_seconds(coordinator_cpu);
  co.set_messaging_cpu_seconds(messaging_cpu);
  co.set_link_codec_seconds(link_codec);
  co.set_output_seconds(output_seconds);
  co.set_wall_seconds(wall_seconds());
}

void TimeLedger::restore(const lbmdem::checkpoint::CoordinatorState& co) {
  fluid_seconds = co.fluid_seconds();
  dem_seconds = co.dem_seconds();
  dem_overlapped = co.dem_overlapped_seconds();
  coordinator_cpu_ = co.coordinator_cpu_seconds();
  messaging_cpu_ = co.messaging_cpu_seconds();
  link_codec = co.link_codec_seconds();
  output_seconds = co.output_seconds();
  wall_offset_ = co.wall_seconds();
}

}  // namespace coord
