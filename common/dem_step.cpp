#include "dem_step.hpp"

#include <algorithm>
#include <cmath>

namespace lbmdem {

coupling::Envelope dem_advance_request(std::int64_t step, int substeps, bool contacts, coupling::HydroLoads loads) {
  coupling::Envelope env;
  env.set_step(step);
  auto* adv = env.mutable_advance();
  adv->set_steps(1);
  adv->set_substeps(substeps);
  adv->set_contacts(contacts);
  *adv->mutable_loads() = std::move(loads);
  return env;
}

DemVerdict judge_dem_reply(const coupling::Envelope& reply, std::int64_t step, int n, const DemLimits& limits) {
  if (!reply.has_advanced()) return DemVerdict::kNoStates;
  const auto& a = reply.advanced();
  if (reply.step() != step || a.step() != step) return DemVerdict::kWrongStep;
  if (a.substeps_done() != limits.substeps) return DemVerdict::kWrongSubsteps;
  if (a.clock_substeps() != step * limits.substeps) return DemVerdict::kWrongClock;
  const auto& p = a.particles();
  if (p.id_size() != n || p.radius_size() != n || p.position_size() != 3 * n || p.velocity_size() != 3 * n ||
      p.angular_velocity_size() != 3 * n)
    return DemVerdict::kWrongSizes;
  const auto& h = a.health();
  if (!h.finite()) return DemVerdict::kNotFinite;
  if (h.max_overlap_ratio() > limits.max_overlap_ratio) return DemVerdict::kOverlap;
  if (limits.max_particle_speed > 0 && h.max_speed() > limits.max_particle_speed) return DemVerdict::kSpeed;
  return DemVerdict::kOk;
}

double max_particle_speed(const coupling::ParticleStates& states) {
  double v2max = 0;
  const auto& v = states.velocity();
  for (int k = 0; k + 2 < v.size(); k += 3)
    v2max = std::max(v2max, v[k] * v[k] + v[k + 1] * v[k + 1] + v[k + 2] * v[k + 2]);
  return std::sqrt(v2max);
}

}  // namespace lbmdem
