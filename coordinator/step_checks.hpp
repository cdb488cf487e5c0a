// The coordinator's judgement of each server's reply at a step: the fluid's health at the
// checks (speed, density, finite populations) and the DEM's reply (DESIGN.md section 3, item 5:
// step, sub-step count and clock; then finite states, overlaps and speeds). What fails is
// thrown as PeerError (a reply that breaks the protocol) or Unstable (exit 4), each message
// naming the step, the place and the likely cause.
#pragma once

#include <cstdint>
#include <functional>
#include <string>

#include "coupling.pb.h"
#include "dem_step.hpp"
#include "run_state.hpp"
#include "scene.hpp"

namespace coord {

class StepChecks {
 public:
  // `ask_fluid(request)`: a request to the fluid server, made only once a check has failed (a
  // snapshot, to name the worst cell); when it throws PeerError the cell goes unnamed.
  using Snapshot = std::function<lbmdem::coupling::Envelope(lbmdem::coupling::Envelope request)>;
  StepChecks(const ResolvedScene& scene, RunState& state, const std::string& dem_name, Snapshot ask_fluid)
      : s_(scene), st_(state), dem_name_(dem_name), ask_fluid_(std::move(ask_fluid)) {}

  // The health of the fluid at `step` becomes the run's latest (and its Mach number counts).
  void fluid_health(const lbmdem::coupling::Health& h, std::int64_t step);
  // The DEM's reply for `target`; its overlap counts and its health becomes the run's latest.
  void dem_reply(const lbmdem::coupling::Envelope& reply, std::int64_t target);
  // The limits dem_reply applies (the direct path's fluid server applies them too).
  lbmdem::DemLimits dem_limits() const;

 private:
  std::string fluid_cause(double max_speed) const;
  std::string dem_cause() const;
  std::string worst_cell(std::int64_t step, bool speed) const;
  std::string at_cell(std::int64_t cell) const;
  std::string overlapping_pair(const lbmdem::coupling::ParticleStates& p) const;

  const ResolvedScene& s_;
  RunState& st_;
  const std::string& dem_name_;  // the DEM server's name, set when it starts
  Snapshot ask_fluid_;
};

}  // namespace coord
