#include "step_checks.hpp"

#include <cmath>
#include <iomanip>
#include <sstream>
#include <vector>

#include "transport.hpp"

namespace coord {

namespace pb = lbmdem::pb;

namespace {

std::string num(double v) {
  std::ostringstream out;
  out << std::setprecision(6) << v;
  return out.str();
}

}  // namespace

// " at cell (x, y, z)" of a lattice index, or "" for -1.
std::string StepChecks::at_cell(std::int64_t cell) const {
  if (cell < 0) return "";
  const auto& f = s_.fluid;
  const std::int64_t x = cell % f.nx, y = (cell / f.nx) % f.ny, z = cell / (std::int64_t(f.nx) * f.ny);
  return " at cell (" + std::to_string(x) + ", " + std::to_string(y) + ", " + std::to_string(z) + ")";
}

// Likely causes of a fluid instability, from the set-up (issue 6 part 1).
std::string StepChecks::fluid_cause(double max_speed) const {
  constexpr double cs = 0.57735026918962576;
  const auto& f = s_.fluid;
  std::ostringstream c;
  c << "tau = " << f.tau << ", largest lattice speed " << max_speed << " (Mach " << max_speed / cs << ")";
  std::vector<std::string> why;
  // BGK's stable speed shrinks as tau -> 1/2 (the effective viscosity (tau - 1/2)/3 vanishes).
  if (f.tau < 0.55) why.push_back("tau too close to 1/2 for this velocity: raise tau (coarser dt) or lower the speed");
  if (max_speed > 0.1 || !std::isfinite(max_speed))
    why.push_back("Mach number too high: lower the pressure gradient / body force, or a smaller dt (dx)");
  if (s_.has_particles && s_.min_density_ratio > 0 && s_.min_density_ratio < 1.2)
    why.push_back("particles nearly as light as the fluid or lighter (density ratio " + num(s_.min_density_ratio) +
                  "): the explicit IMB coupling tolerates little added mass");
  if (why.empty())
    why.push_back("the flow outgrew the limits: check the driving force and the scene's stability limits");
  c << "; likely cause: ";
  for (std::size_t i = 0; i < why.size(); ++i) c << (i ? "; or " : "") << why[i];
  return c.str();
}

// The cell where `quantity` (speed or density deviation) is worst, from a snapshot (only after a
// check failed, so its cost does not matter).
std::string StepChecks::worst_cell(std::int64_t step, bool speed) const {
  pb::Envelope env;
  env.set_step(step);
  env.mutable_snapshot_request()->set_fields(true);
  pb::Envelope reply;
  try {
    reply = ask_fluid_(env);
  } catch (const lbmdem::PeerError&) {
    return "";
  }
  const auto& snap = reply.snapshot();
  const auto& f = s_.fluid;
  if (snap.density_size() != f.cells() || snap.velocity_size() != 3 * f.cells()) return "";
  std::int64_t worst = -1;
  double value = -1;
  for (std::int64_t c = 0; c < f.cells(); ++c) {
    if (!f.solid.empty() && f.solid[std::size_t(c)]) continue;
    double v;
    if (speed) {
      const double ux = snap.velocity(int(3 * c)), uy = snap.velocity(int(3 * c + 1)),
                   uz = snap.velocity(int(3 * c + 2));
      v = std::sqrt(ux * ux + uy * uy + uz * uz);
    } else {
      v = std::abs(snap.density(int(c)) - 1.0);
    }
    if (!std::isfinite(v)) v = HUGE_VAL;
    if (v > value) value = v, worst = c;
  }
  if (worst < 0) return "";
  return at_cell(worst) + " [" + (speed ? "lattice speed " : "density deviation ") + num(value) + "]";
}

void StepChecks::fluid_health(const pb::Health& h, std::int64_t step) {
  constexpr double cs = 0.57735026918962576;
  st_.fluid_health = h;
  st_.have_fluid_health = true;
  st_.max_mach = std::max(st_.max_mach, h.max_speed() / cs);
  const std::string at = "fluid became unstable at step " + std::to_string(step) + ": ";
  if (!h.finite())
    throw Unstable(at + "non-finite populations" + at_cell(h.first_bad_index()) + "; " + fluid_cause(NAN));
  if (h.max_speed() > s_.max_lattice_speed)
    throw Unstable(at + "lattice speed " + num(h.max_speed()) + " above the limit " + num(s_.max_lattice_speed) +
                   " (stability.max_lattice_speed)" + worst_cell(step, true) + "; " + fluid_cause(h.max_speed()));
  const double dev = std::max(std::abs(h.min_density() - 1.0), std::abs(h.max_density() - 1.0));
  if (dev > s_.max_density_deviation)
    throw Unstable(at + "density " + num(h.min_density()) + " .. " + num(h.max_density()) +
                   " (lattice units) deviates by more than " + num(s_.max_density_deviation) +
                   " (stability.max_density_deviation)" + worst_cell(step, false) + "; " + fluid_cause(h.max_speed()));
}

// The most overlapping pair of a reply (only after a check failed; O(N^2), so for N <= 20000).
std::string StepChecks::overlapping_pair(const pb::ParticleStates& p) const {
  const int n = p.id_size();
  if (n > 20000) return "";
  double worst = 0;
  int wi = -1, wj = -1;
  for (int i = 0; i < n; ++i)
    for (int j = i + 1; j < n; ++j) {
      double d2 = 0;
      for (int a = 0; a < 3; ++a) {
        double d = p.position(3 * i + a) - p.position(3 * j + a);
        if (s_.periodic[a]) d -= s_.size[a] * std::round(d / s_.size[a]);
        d2 += d * d;
      }
      const double ri = p.radius(i), rj = p.radius(j);
      const double ratio = (ri + rj - std::sqrt(d2)) / std::min(ri, rj);
      if (ratio > worst) worst = ratio, wi = i, wj = j;
    }
  if (wi < 0) return "";
  return " between particles " + std::to_string(p.id(wi)) + " and " + std::to_string(p.id(wj));
}

// Likely causes of a particle instability.
std::string StepChecks::dem_cause() const {
  std::vector<std::string> why;
  const double sub = s_.dt / s_.dem_substeps;
  if (s_.dem_contact_time > 0 && sub > s_.dem_contact_time / 20)
    why.push_back("the DEM step " + num(sub) + " s is " + num(sub / s_.dem_contact_time) + " of the contact time " +
                  num(s_.dem_contact_time) + " s (" + s_.dem_contact_estimate + ")" +
                  ": too large for the contact (raise time.dem_substeps)");
  if (s_.has_fluid && s_.min_density_ratio > 0 && s_.min_density_ratio < 1.2)
    why.push_back("a particle lighter than the explicit coupling tolerates (particle/fluid density ratio " +
                  num(s_.min_density_ratio) + ")");
  if (why.empty())
    why.push_back("loads beyond what the contact stiffness holds (raise the stiffness), or a DEM step too large");
  std::string out = "likely cause: ";
  for (std::size_t i = 0; i < why.size(); ++i) out += (i ? "; or " : "") + why[i];
  return out;
}

lbmdem::DemLimits StepChecks::dem_limits() const {
  lbmdem::DemLimits l;
  l.substeps = s_.dem_substeps;
  l.max_overlap_ratio = s_.max_overlap;
  l.max_particle_speed = s_.max_particle_speed;
  return l;
}

void StepChecks::dem_reply(const pb::Envelope& reply, std::int64_t target) {
  // DESIGN.md section 3, item 5: the reply's step, sub-step count and integer clock must match.
  // The rules are judge_dem_reply's (common/dem_step.hpp), which the direct path applies too.
  using V = lbmdem::DemVerdict;
  const int n = st_.states.id_size();
  const V verdict = lbmdem::judge_dem_reply(reply, target, n, dem_limits());
  if (verdict == V::kNoStates) throw lbmdem::PeerError(dem_name_, target, "answered advance without a state reply");
  const auto& a = reply.advanced();
  if (verdict == V::kWrongStep)
    throw lbmdem::PeerError(dem_name_, target,
                            "reply is for step " + std::to_string(a.step()) + ", expected " + std::to_string(target));
  if (verdict == V::kWrongSubsteps)
    throw lbmdem::PeerError(
        dem_name_, target,
        "took " + std::to_string(a.substeps_done()) + " sub-steps, expected " + std::to_string(s_.dem_substeps));
  if (verdict == V::kWrongClock)
    throw lbmdem::PeerError(dem_name_, target,
                            "clock at sub-step " + std::to_string(a.clock_substeps()) + ", expected " +
                                std::to_string(target * s_.dem_substeps));
  if (verdict == V::kWrongSizes)
    throw lbmdem::PeerError(dem_name_, target, "returned particle arrays of the wrong size");
  const auto& p = a.particles();
  const auto& h = a.health();
  st_.max_overlap = std::max(st_.max_overlap, h.max_overlap_ratio());
  st_.dem_health = h;
  const std::string at = "particles became unstable at step " + std::to_string(target) + ": ";
  auto id_at = [&](std::int64_t index) {
    return index >= 0 && index < p.id_size() ? "particle " + std::to_string(p.id(int(index)))
                                             : std::string("a particle");
  };
  if (verdict == V::kOk && !std::isfinite(h.kinetic_energy()))
    throw Unstable(at + "their kinetic energy is not finite; " + dem_cause());
  if (verdict == V::kNotFinite)
    throw Unstable(at + id_at(h.first_bad_index()) + " has a non-finite state; " + dem_cause());
  if (verdict == V::kOverlap)
    throw Unstable(at + "an overlap of " + num(h.max_overlap_ratio()) + " radii, above the limit " +
                   num(s_.max_overlap) + " (stability.max_overlap)" + overlapping_pair(p) + "; " + dem_cause());
  if (verdict == V::kSpeed) {
    std::int64_t fastest = -1;
    double v2max = -1;
    for (int i = 0; i < n; ++i) {
      const double v2 = p.velocity(3 * i) * p.velocity(3 * i) + p.velocity(3 * i + 1) * p.velocity(3 * i + 1) +
                        p.velocity(3 * i + 2) * p.velocity(3 * i + 2);
      if (v2 > v2max) v2max = v2, fastest = i;
    }
    throw Unstable(at + id_at(fastest) + " moves at " + num(h.max_speed()) + " m/s, above the limit " +
                   num(s_.max_particle_speed) + " m/s (stability.max_particle_speed)" +
                   (s_.has_fluid ? " (half a cell per coupling step)" : "") + "; " + dem_cause());
  }
}

}  // namespace coord
