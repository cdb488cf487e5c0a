// One coupling step of DESIGN.md section 3 (LBM step n -> n+1), written once for both coupling
// paths: the coordinator's hub (coordinator/coupling_loop.cpp) and the fluid server's direct path
// (fluid_server/service/fluid_service.cpp). Each path gives the step its two halves as it
// reaches them; coupling_step() runs them in the contract's order and judges the DEM's reply.
#pragma once

#include <cstdint>
#include <exception>

#include "dem_step.hpp"

namespace lbmdem {

class StepHalves {
 public:
  virtual ~StepHalves() = default;
  // 1-2. The particle states at t_n go to the fluid; the hydrodynamic loads (SI) come back.
  virtual coupling::HydroLoads fluid_loads(std::int64_t step) = 0;
  // 3. The DEM's advance request goes out.
  virtual void dem_send(const coupling::Envelope& request) = 0;
  // The rest of the fluid's step (its sweep) while the DEM advances; nothing where the fluid
  // server runs it on its own after answering with the loads.
  virtual void fluid_finish() = 0;
  // 4. The DEM's reply: states at t_{n+1}, its sub-step count and its clock.
  virtual coupling::Envelope dem_receive() = 0;
};

struct StepOutcome {
  coupling::Envelope dem_request;  // what went to the DEM (its loads are those of the step)
  coupling::Envelope dem_reply;    // empty when the DEM failed
  // What the DEM's send or receive threw (a PeerError); the fluid's half still finished.
  std::exception_ptr dem_failure;
  // 5. The reply against the step, the sub-step count, the clock and the limits (kNoStates when
  // the DEM failed).
  DemVerdict verdict = DemVerdict::kNoStates;
};

// Runs step `step` (n + 1) for `particles` particles. What the fluid's half throws goes to the
// caller at once; a PeerError of the DEM's half is kept in the outcome.
StepOutcome coupling_step(StepHalves& halves, std::int64_t step, int particles, const DemLimits& limits, bool contacts);

}  // namespace lbmdem
