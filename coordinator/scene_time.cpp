// Scene sections: time (sub-steps, server timeout, the coupling step without fluid, run length).
#include <algorithm>
#include <cmath>

#include "scene_sections.hpp"

namespace coord {

namespace sc = lbmdem::scene;

namespace {
// The longest run, in coupling steps (time.steps, or time.duration / dt).
constexpr std::int64_t kMostSteps = 1000000000000;
}  // namespace

void resolve_time_settings(const Where& root, ResolvedScene& r) {
  const sc::Scene& s = r.scene;
  if (!s.has_time()) root.fail("time", "missing (required): run length");
  const Where wt = root.child("time");
  const sc::Time& t = s.time();
  if (t.has_dem_substeps()) {
    if (t.dem_substeps() < 1 || t.dem_substeps() > 100000)
      wt.fail("dem_substeps", "must be in [1, 100000], got " + std::to_string(t.dem_substeps()));
    r.dem_substeps = t.dem_substeps();
  }
  if (t.has_server_timeout()) {
    if (!(t.server_timeout() >= kShortestServerTimeout && t.server_timeout() <= kLongestServerTimeout))
      wt.fail("server_timeout", "must be in [" + num(kShortestServerTimeout) + ", " + num(kLongestServerTimeout) +
                                    "] s, got " + num(t.server_timeout()));
    r.server_timeout = t.server_timeout();
  }
}

// Without a fluid the scene gives the coupling step itself.
void resolve_step_without_fluid(const Where& root, ResolvedScene& r) {
  const sc::Scene& s = r.scene;
  const Where wt = root.child("time");
  const sc::Time& t = s.time();
  if (!t.has_dt()) wt.fail("dt", "missing: a scene without fluid needs the coupling step time.dt [s]");
  require_positive(wt, "dt", true, t.dt(), "s");
  r.dt = t.dt();
}

std::vector<Factor> dt_factors(const Where& root, const ResolvedScene& r) {
  const sc::Scene& s = r.scene;
  if (!s.has_fluid()) return {{root.child("time"), "dt", s.time().dt(), 1}};
  const Where wf = root.child("fluid");
  const sc::Fluid& fl = s.fluid();
  if (fl.time_step_case() == sc::Fluid::kDt) return {{wf, "dt", fl.dt(), 1}};
  return {{wf, "tau", fl.tau(), 1, (fl.tau() - 0.5) / 3},
          {wf, "dx", fl.dx(), 2},
          {wf, "kinematic_viscosity", fl.kinematic_viscosity(), -1}};
}

// time.dt against the fluid's step, the run length in steps, and what the time section derives
// from them: the simulated time and the DEM sub-step.
void resolve_run_length(const Where& root, ResolvedScene& r) {
  const Where wt = root.child("time");
  const sc::Time& t = r.scene.time();
  // Written to refuse a NaN time.dt as well (it compared false, and was ignored).
  if (r.has_fluid && t.has_dt() && !(std::abs(t.dt() - r.dt) <= 1e-9 * r.dt))
    wt.fail("dt",
            "conflicts with the LBM step " + num(r.dt) + " s of the fluid (it is " + num(t.dt()) + " s); leave it out");

  switch (t.length_case()) {
    case sc::Time::kSteps:
      if (t.steps() < 1) wt.fail("steps", "must be >= 1, got " + std::to_string(t.steps()));
      // The cap of a duration's steps below, for the same reason: a run beyond it cannot end.
      if (t.steps() > kMostSteps)
        wt.fail("steps", "is " + std::to_string(t.steps()) + " steps; too many (at most 1e12)");
      r.steps = t.steps();
      break;
    case sc::Time::kDuration:
      if (!(t.duration() > 0) || !std::isfinite(t.duration()))
        wt.fail("duration", "must be > 0 s, got " + num(t.duration()));
      {
        // In double: no overflow. At least one step, however short the duration.
        const double steps = std::max(1.0, std::ceil(t.duration() / r.dt - 1e-9));
        if (!(steps <= double(kMostSteps))) wt.fail("duration", "is " + num(steps) + " steps; too many (at most 1e12)");
        r.steps = std::int64_t(steps);
      }
      break;
    default:
      wt.fail("steps", "missing (required): give time.steps or time.duration");
  }
  // The DEM's sub-step (DemSetup.substep), refused at 0 or subnormal: the particles would not move.
  const std::vector<Factor> dt = dt_factors(root, r);
  if (r.scene.has_particles() && r.scene.particles().particle_size() > 0)
    require_in_range(r.dt / r.dem_substeps, joined(dt, {{wt, "dem_substeps", double(r.dem_substeps), -1}}),
                     "the DEM sub-step dt / dem_substeps", " s");
  // The simulated time of the last step (every frame's and series row's time is at most that).
  const Factor length = t.length_case() == sc::Time::kSteps ? Factor{wt, "steps", double(t.steps()), 1}
                                                            : Factor{wt, "duration", t.duration(), 1};
  require_in_range(double(r.steps) * r.dt, joined({length}, dt), "the simulated time steps x dt", " s");
}

}  // namespace coord
