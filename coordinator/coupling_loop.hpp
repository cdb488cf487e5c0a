// The coupling loop's steps: each call takes the run from RunState::step to its next step (a
// coupling step on the hub) or to its next event (the fluid alone; the direct path), through
// lbmdem::coupling_step (common/coupling_step.hpp) wherever fluid and particles are coupled.
// Every reply is judged by StepChecks before the step counts; the time goes to the ledger.
#pragma once

#include <cstdint>

#include "ledger.hpp"
#include "run_state.hpp"
#include "scene.hpp"
#include "servers.hpp"
#include "step_checks.hpp"
#include "timeline.hpp"

namespace coord {

class CouplingLoop {
 public:
  CouplingLoop(const ResolvedScene& scene, const RunOptions& options, ServerSet& servers, RunState& state,
               TimeLedger& ledger, StepChecks& checks, const Timeline& timeline)
      : s_(scene),
        opt_(options),
        servers_(servers),
        st_(state),
        ledger_(ledger),
        checks_(checks),
        timeline_(timeline) {}

  // Advances the run and sets st_.step to the step reached (an event or the next step).
  void advance();

 private:
  class HubHalves;
  void hub_step();              // fluid and/or particles, one step, four messages
  void fluid_to_next_event();   // no particles: no per-step exchange
  void direct_to_next_event();  // the fluid server drives the steps and exchanges with the DEM

  const ResolvedScene& s_;
  const RunOptions& opt_;
  ServerSet& servers_;
  RunState& st_;
  TimeLedger& ledger_;
  StepChecks& checks_;
  const Timeline& timeline_;
  // The hub: the latest fluid reply came before its sweep (completes_after_reply), and the DEM
  // compute of that step, counted as overlapped with the sweep the next fluid reply reports.
  bool fluid_split_ = false;
  double split_dem_seconds_ = -1;
};

}  // namespace coord
