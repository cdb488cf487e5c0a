// Scene section: the limits of the instability checks, and the set-ups they would stop at once.
#include <algorithm>
#include <cmath>

#include "scene_sections.hpp"

namespace coord {

namespace sc = lbmdem::scene;

void resolve_stability(const Where& root, ResolvedScene& r) {
  const Where wst = root.child("stability");
  const sc::Stability& st = r.scene.stability();
  if (st.has_check_interval() && st.check_interval() < 1)
    wst.fail("check_interval", "must be >= 1 step, got " + std::to_string(st.check_interval()));
  r.check_interval = st.has_check_interval() ? st.check_interval() : std::min<std::int64_t>(200, r.report_interval);
  auto limit = [&](const char* field, bool has, double v, double dflt, double lo, double hi, bool hi_open) {
    if (!has) return dflt;
    if (!std::isfinite(v) || !(v > lo) || (hi_open ? !(v < hi) : !(v <= hi)))
      wst.fail(field, "must be in (" + num(lo) + ", " + num(hi) + (hi_open ? ")" : "]") + ", got " + num(v));
    return v;
  };
  r.max_lattice_speed = limit("max_lattice_speed", st.has_max_lattice_speed(), st.max_lattice_speed(), 0.4, 0,
                              0.57735026918962576, false);
  r.max_density_deviation =
      limit("max_density_deviation", st.has_max_density_deviation(), st.max_density_deviation(), 0.5, 0, 1, true);
  r.max_overlap = limit("max_overlap", st.has_max_overlap(), st.max_overlap(), 0.5, 0, 1, false);
  r.max_particle_speed = limit("max_particle_speed", st.has_max_particle_speed(), st.max_particle_speed(),
                               r.has_fluid ? 0.5 * r.fluid.dx / r.dt : 0.0, 0, 1e300, false);
}

// Set-ups the stability checks would stop at once (exit 4) are refused here, before any server
// starts (the checks compare with > as these do).
void refuse_unstable_start(const Where& root, ResolvedScene& r) {
  const sc::Scene& s = r.scene;
  if (r.has_fluid) {
    // A force along a walled axis is held by the walls: at rest, grad p = F with p = c_s^2 rho in
    // lattice units, so rho spans 3 |F*| (n - 1) across the n cell centres, +-1.5 |F*| (n - 1)
    // about rho0 (the mass, and so the mean, is kept; test Walls.ForceIntoAWallIs...). From the
    // uniform start the sound waves first swing to about twice that (the same test): beyond
    // max_density_deviation the density check would stop the run.
    for (int a = 0; a < 3; ++a) {
      if (r.periodic[a] || r.fluid.body_force[a] == 0) continue;
      const int n = a == 0 ? r.fluid.nx : a == 1 ? r.fluid.ny : r.fluid.nz;
      const double deviation = 1.5 * std::abs(r.fluid.body_force[a]) * (n - 1);
      const std::string what = "along the walled " + std::string(kAxis[a]) +
                               " axis is held by a hydrostatic density gradient of +-" + num(deviation) +
                               " about rho0 at rest (1.5 |G*| (n - 1))";
      if (2 * deviation > r.max_density_deviation)
        root.child("fluid").fail("pressure_gradient", what +
                                                          "; from the uniform start the sound waves swing to "
                                                          "about twice that, above the stability limit "
                                                          "max_density_deviation = " +
                                                          num(r.max_density_deviation));
      if (deviation > 0.01)
        r.warnings.push_back("the pressure gradient " + what + ": compressibility errors of that order");
    }
    // A starting velocity beyond the speed limits.
    const auto& u = r.fluid.initial_velocity;
    const double u_lat = std::sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
    if (u_lat > r.max_lattice_speed)
      root.child("fluid").fail("initial_velocity", "is " + num(u_lat) +
                                                       " in lattice units (|u| dt/dx), above "
                                                       "the stability limit max_lattice_speed = " +
                                                       num(r.max_lattice_speed) + "; refine dt or dx");
    if (u_lat > 0.1)
      r.warnings.push_back("initial lattice velocity " + num(u_lat) + " (Mach " + num(u_lat / kCs) +
                           ") is above 0.1: compressibility errors of a few per cent");
  }
  if (r.has_particles && r.max_particle_speed > 0) {
    const sc::Particles& P = s.particles();
    for (int i = 0; i < P.particle_size(); ++i) {
      const auto& p = P.particle(i);
      if (p.kind() == sc::Particle::FIXED) continue;  // held at rest whatever its velocity
      const double v = std::hypot(p.velocity().x(), p.velocity().y(), p.velocity().z());
      if (v > r.max_particle_speed)
        root.child("particles")
            .child("particle", i)
            .fail("velocity", "is " + num(v) +
                                  " m/s, above the stability limit max_particle_speed = " + num(r.max_particle_speed) +
                                  " m/s" + (s.stability().has_max_particle_speed() ? "" : " (0.5 dx/dt)"));
    }
  }
}

}  // namespace coord
