#include "coupling_step.hpp"

#include "transport.hpp"

namespace lbmdem {

StepOutcome coupling_step(StepHalves& halves, std::int64_t step, int particles, const DemLimits& limits,
                          bool contacts) {
  StepOutcome out;
  out.dem_request = dem_advance_request(step, limits.substeps, contacts, halves.fluid_loads(step));
  bool sent = false;
  try {
    halves.dem_send(out.dem_request);
    sent = true;
  } catch (const PeerError&) {
    out.dem_failure = std::current_exception();
  }
  halves.fluid_finish();
  if (sent) {
    try {
      out.dem_reply = halves.dem_receive();
    } catch (const PeerError&) {
      out.dem_failure = std::current_exception();
    }
  }
  if (!out.dem_failure) out.verdict = judge_dem_reply(out.dem_reply, step, particles, limits);
  return out;
}

}  // namespace lbmdem
