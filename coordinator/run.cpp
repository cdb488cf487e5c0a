// A run's lifecycle (DESIGN.md sections 3 and 5): the output directory checked, the servers
// started and greeted, the output begun, the servers set up (and restored on resume), the
// coupling loop to the last step with the output due at each event, the servers ended; then the
// way the run ended becomes its status in summary.json and its exit code.
#include "run.hpp"

#include <signal.h>

#include <cstring>
#include <iostream>

#include "checkpoint.hpp"
#include "coupling_loop.hpp"
#include "ledger.hpp"
#include "run_record.hpp"
#include "run_state.hpp"
#include "servers.hpp"
#include "step_checks.hpp"
#include "timeline.hpp"

namespace coord {

std::atomic<int> g_run_signal{0};

namespace {

extern "C" void on_signal(int sig) { g_run_signal = sig; }

// SIGINT and SIGTERM end the run at its next step (exit 130), keeping what was written.
class SignalGuard {
 public:
  SignalGuard() {
    struct sigaction sa {};
    sa.sa_handler = on_signal;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, &old_int_);
    sigaction(SIGTERM, &sa, &old_term_);
    g_run_signal = 0;
  }
  ~SignalGuard() {
    sigaction(SIGINT, &old_int_, nullptr);
    sigaction(SIGTERM, &old_term_, nullptr);
  }

 private:
  struct sigaction old_int_ {
  }, old_term_{};
};

struct Ending {
  std::string status = "done", message;
  int code = kExitDone;
};

class Run {
 public:
  Run(const ResolvedScene& scene, const RunOptions& options, std::ostream& log)
      : s_(scene),
        opt_(options),
        log_(log),
        servers_(scene, options, log, state_.step),
        checks_(scene, state_, servers_.dem.name,
                [this](lbmdem::pb::Envelope env) { return servers_.fluid.request(env); }),
        timeline_(scene, options),
        loop_(scene, options, servers_, state_, ledger_, checks_, timeline_),
        record_(scene, options, log, state_, ledger_, servers_) {}

  int execute();

 private:
  void begin();
  void loop();
  void write_due();
  void fail(Ending& ending);
  void finish(Ending& ending);

  const ResolvedScene& s_;
  const RunOptions& opt_;
  std::ostream& log_;
  RunState state_;
  TimeLedger ledger_;
  ServerSet servers_;
  StepChecks checks_;
  Timeline timeline_;
  CouplingLoop loop_;
  RunRecord record_;
  bool memory_logged_ = false;
};

// Up to the first step: nothing is written before both servers have accepted the scene; on
// resume, before they have taken their states back (a state they refuse leaves the directory as
// it was).
void Run::begin() {
  check_output_dir(opt_.out_dir);        // before any server starts: an unusable --out is bad input
  check_output_space(opt_.out_dir, s_);  // a resumed run copies the kept frames into a new run.h5
  check_checkpoint_size(s_, opt_);
  servers_.start();
  servers_.handshake();
  servers_.choose_coupling_path();
  if (!opt_.resume) record_.begin(-1);
  servers_.set_up();
  if (s_.has_particles) state_.states = s_.dem.particles();
  if (opt_.resume) {
    restore_checkpoint(opt_.resume->checkpoint, s_, state_, ledger_, servers_, log_);
    record_.begin(state_.step);
  }
}

void Run::loop() {
  ledger_.begin_loop(servers_.pids());
  if (s_.write_initial && !opt_.resume) {
    if (s_.has_fluid) record_.write_fields(0);
    if (s_.has_particles) record_.write_particles(0);
  }
  while (state_.step < s_.steps) {
    throw_if_interrupted();
    loop_.advance();
    write_due();
  }
  record_.end_progress_line();
}

// What is due at the step reached: field and particle frames, the report, a checkpoint.
void Run::write_due() {
  const std::int64_t step = state_.step;
  if (timeline_.fields_due(step)) record_.write_fields(step);
  if (timeline_.particles_due(step)) record_.write_particles(step);
  if (timeline_.report_due(step)) {
    record_.report(step);
    if (!memory_logged_) servers_.log_memory(step), memory_logged_ = true;
  }
  if (timeline_.checkpoint_due(step)) write_checkpoint(s_, opt_, state_, ledger_, servers_, log_);
}

// After a failure: every server ended now, what was written kept. A failed server is ended by
// signal; the others are asked to shut down first.
void Run::fail(Ending& ending) {
  ledger_.close_loop_cpu();  // ended inside the loop: its coupling CPU up to here
  record_.end_progress_line();
  log_ << "coordinator: " << ending.message << "\n";
  if (ending.code == kExitServerFailed) servers_.kill_now();
  servers_.end();
}

// Each part of the output closed on its own: a run.h5 that cannot be closed (a full disk) must
// not cost the summary. A run that got this far but cannot finish its output did not succeed.
void Run::finish(Ending& ending) {
  for (const auto& what : record_.close()) {
    log_ << "coordinator: " << what << "\n";
    if (ending.code != kExitDone) continue;
    ending = {"output_failed", what, kExitOutputFailed};
  }
  try {
    // Also when the output failed as it began (RunWriter not built), if its directory is there.
    if (record_.began() && std::filesystem::is_directory(opt_.out_dir))
      record_.write_summary(ending.status, ending.message);
  } catch (const std::exception& e) {
    log_ << "coordinator: could not write summary.json: " << e.what() << "\n";
    if (ending.code == kExitDone) ending.code = kExitOutputFailed;
  }
  if (ending.code == kExitDone)
    log_ << "coordinator: done, " << state_.step << " steps in " << ledger_.wall_seconds() << " s; output in "
         << opt_.out_dir.string() << "\n";
}

int Run::execute() {
  SignalGuard signals;
  Ending ending;
  try {
    begin();
    loop();
    ledger_.end_loop();
    servers_.log_memory(state_.step);
    servers_.end();
  } catch (const Interrupted& i) {
    ending = {"interrupted",
              std::string("interrupted by signal ") + strsignal(i.signal) + " at step " + std::to_string(state_.step),
              kExitInterrupted};
  } catch (const InputError& e) {
    ending = {"bad_input", e.what(), kExitBadInput};
  } catch (const lbmdem::PeerError& e) {
    ending = {"server_failed", e.what(), kExitServerFailed};
  } catch (const Unstable& e) {
    ending = {"unstable", e.what(), kExitUnstable};
  } catch (const OutputError& e) {
    ending = {"output_failed", e.what(), kExitOutputFailed};
  }
  if (ending.code != kExitDone) fail(ending);
  finish(ending);
  return ending.code;
}

}  // namespace

int run_scene(const ResolvedScene& scene, const RunOptions& options, std::ostream& log) {
  Run run(scene, options, log);
  return run.execute();
}

}  // namespace coord
