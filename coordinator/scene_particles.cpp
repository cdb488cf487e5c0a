// Scene section: the particles (contact model and parameters, walls, the particle list, the DEM
// step against the contact time), resolved into the DEM server's setup message.
#include <algorithm>
#include <cmath>
#include <numbers>
#include <unordered_map>
#include <utility>
#include <vector>

#include "scene_sections.hpp"

namespace coord {

namespace sc = lbmdem::scene;

namespace {

using Plane = std::pair<std::array<double, 3>, std::array<double, 3>>;  // point, unit normal

// Extremes of the particle list that the later checks use.
struct ParticleExtent {
  double min_mass = 1e300, max_radius = 0, min_radius = 1e300;
};

// The contact model and its parameters.
void resolve_contact(const Where& wp, const sc::Particles& P, lbmdem::coupling::DemSetup& d) {
  if (!sc::Particles::ContactModel_IsValid(P.contact_model()))
    wp.fail("contact_model", "has no value " + std::to_string(P.contact_model()) +
                                 ": use LINEAR, HERTZ_MINDLIN or JKR");
  const bool linear = P.contact_model() == sc::Particles::LINEAR ||
                      P.contact_model() == sc::Particles::CONTACT_MODEL_UNSPECIFIED;
  const bool jkr = P.contact_model() == sc::Particles::JKR;
  d.set_contact_model(linear ? "linear" : jkr ? "jkr" : "hertz-mindlin");
  if (linear) {
    require_positive(wp, "normal_stiffness", P.has_normal_stiffness(), P.normal_stiffness(), "N/m");
    d.set_normal_stiffness(P.normal_stiffness());
    if (P.has_tangential_stiffness()) {
      require_positive(wp, "tangential_stiffness", true, P.tangential_stiffness(), "N/m");
      d.set_tangential_stiffness(P.tangential_stiffness());
    }
    for (const char* f : {"youngs_modulus", "poisson_ratio", "surface_energy", "wall_surface_energy"})
      if (P.GetReflection()->HasField(P, P.GetDescriptor()->FindFieldByName(f)))
        wp.fail(f, "is not used by the linear contact model; choose contact_model: JKR or HERTZ_MINDLIN");
  } else {
    require_positive(wp, "youngs_modulus", P.has_youngs_modulus(), P.youngs_modulus(), "Pa");
    d.set_youngs_modulus(P.youngs_modulus());
    const double nu_p = P.has_poisson_ratio() ? P.poisson_ratio() : 0.3;
    if (!(nu_p > -1 && nu_p <= 0.5)) wp.fail("poisson_ratio", "must be in (-1, 0.5], got " + num(nu_p));
    d.set_poisson_ratio(nu_p);
    if (P.has_normal_stiffness()) wp.fail("normal_stiffness", "is for the linear model; this model uses youngs_modulus");
    if (P.has_tangential_stiffness())
      wp.fail("tangential_stiffness", "is for the linear model; this model's tangential stiffness is Mindlin's "
                                      "8 G* a, from youngs_modulus and poisson_ratio");
  }
  if (jkr) {
    const double gamma = P.has_surface_energy() ? P.surface_energy() : 0.0;
    if (!(gamma >= 0) || !std::isfinite(gamma)) wp.fail("surface_energy", "must be >= 0 J/m^2, got " + num(gamma));
    d.set_surface_energy(gamma);
    const double angle = P.has_critical_rolling_angle() ? P.critical_rolling_angle() : 0.01;
    if (!(angle >= 0) || !std::isfinite(angle))
      wp.fail("critical_rolling_angle", "must be >= 0 rad, got " + num(angle));
    d.set_critical_rolling_angle(angle);
    if (P.has_wall_surface_energy() && (!(P.wall_surface_energy() >= 0) || !std::isfinite(P.wall_surface_energy())))
      wp.fail("wall_surface_energy", "must be >= 0 J/m^2, got " + num(P.wall_surface_energy()));
  } else {
    for (const char* f : {"surface_energy", "critical_rolling_angle", "wall_surface_energy", "non_adhesive_walls"}) {
      const auto* fd = P.GetDescriptor()->FindFieldByName(f);
      const bool set = fd->is_repeated() ? P.GetReflection()->FieldSize(P, fd) > 0 : P.GetReflection()->HasField(P, fd);
      if (set) wp.fail(f, "needs an adhesive contact model (contact_model: JKR)");
    }
  }
  const double e = P.has_restitution() ? P.restitution() : 0.5;
  if (!(e > 0 && e <= 1)) wp.fail("restitution", "must be in (0, 1], got " + num(e));
  d.set_restitution(e);
  const double mu_f = P.has_friction() ? P.friction() : 0.5;
  if (!(mu_f >= 0) || !std::isfinite(mu_f)) wp.fail("friction", "must be >= 0, got " + num(mu_f));
  d.set_friction(mu_f);
}

// The box, clock and buoyancy of the DEM setup; its walls: every closed face of the box (adhesive
// unless listed in non_adhesive_walls), then the scene's extra walls, returned as planes.
std::vector<Plane> resolve_walls(const Where& wp, const sc::Particles& P, ResolvedScene& r) {
  auto& d = r.dem;
  std::array<std::array<bool, 2>, 3> non_adhesive{};
  for (int i = 0; i < P.non_adhesive_walls_size(); ++i) {
    const std::string& face = P.non_adhesive_walls(i);
    const int axis = face.empty() ? -1 : face[0] - 'x';
    if (axis < 0 || axis > 2 || face.size() > 2 || (face.size() == 2 && face[1] != '-' && face[1] != '+'))
      wp.fail("non_adhesive_walls", "'" + face + "' is not a face: use x-, x+, y-, y+, z-, z+, x, y or z", i);
    if (r.periodic[axis]) wp.fail("non_adhesive_walls", "'" + face + "' is periodic: it has no wall", i);
    if (face.size() == 1 || face[1] == '-') non_adhesive[axis][0] = true;
    if (face.size() == 1 || face[1] == '+') non_adhesive[axis][1] = true;
  }
  for (int a = 0; a < 3; ++a) {
    d.add_domain_lo(r.origin[a]);
    d.add_domain_hi(r.origin[a] + r.size[a]);
    d.add_gravity(r.gravity[a]);
  }
  d.set_periodic_x(r.periodic[0]);
  d.set_periodic_y(r.periodic[1]);
  d.set_periodic_z(r.periodic[2]);
  d.set_fluid_density(r.has_fluid ? r.fluid.rho0 : 0.0);
  d.set_substeps_per_step(r.dem_substeps);
  d.set_substep(r.dt / r.dem_substeps);
  for (int a = 0; a < 3; ++a) {
    if (r.periodic[a]) continue;
    for (int side = 0; side < 2; ++side) {
      auto* w = d.add_walls();
      for (int k = 0; k < 3; ++k) {
        w->add_point(k == a ? r.origin[a] + side * r.size[a] : r.origin[k]);
        w->add_normal(k == a ? (side == 0 ? 1.0 : -1.0) : 0.0);
      }
      w->set_non_adhesive(non_adhesive[a][side]);
      if (P.has_wall_surface_energy()) w->set_surface_energy(P.wall_surface_energy());
    }
  }
  std::vector<Plane> planes;
  for (int i = 0; i < P.wall_size(); ++i) {
    require_finite(wp.child("wall", i), "point", P.wall(i).point());
    const auto nrm = arr(P.wall(i).normal());
    const double len = std::hypot(nrm[0], nrm[1], nrm[2]);
    if (!(len > 0) || !std::isfinite(len)) wp.child("wall", i).fail("normal", "must be a non-zero vector");
    auto* w = d.add_walls();
    if (P.has_wall_surface_energy()) w->set_surface_energy(P.wall_surface_energy());
    std::array<double, 3> unit{};
    for (int k = 0; k < 3; ++k) {
      w->add_point(arr(P.wall(i).point())[k]);
      unit[k] = nrm[k] / len;
      w->add_normal(unit[k]);
    }
    planes.push_back({arr(P.wall(i).point()), unit});
  }
  return planes;
}

// Each particle checked (inside the box, clear of the walls, resolved by the lattice) and added
// to the setup's states; a repeated id refused.
ParticleExtent resolve_particle_list(const Where& wp, const sc::Particles& P, const std::vector<Plane>& planes,
                                     ResolvedScene& r) {
  auto& d = r.dem;
  auto* st = d.mutable_particles();
  ParticleExtent extent;
  std::vector<std::int64_t> ids;
  for (int i = 0; i < P.particle_size(); ++i) {
    const auto& p = P.particle(i);
    const Where w = wp.child("particle", i);
    const std::int64_t id = p.has_id() ? p.id() : i;
    if (id < 0) w.fail("id", "must be >= 0");
    require_positive(w, "radius", p.has_radius(), p.radius(), "m");
    require_positive(w, "density", p.has_density(), p.density(), "kg/m^3");
    if (!p.has_position()) w.fail("position", "missing (required): particle centre [m]");
    require_finite(w, "position", p.position());
    require_finite(w, "velocity", p.velocity());
    require_finite(w, "angular_velocity", p.angular_velocity());
    if (!sc::Particle::Kind_IsValid(p.kind()))
      w.fail("kind", "has no value " + std::to_string(p.kind()) + ": use FREE, FIXED or PRESCRIBED");
    const auto x = arr(p.position());
    for (int a = 0; a < 3; ++a) {
      const double lo = r.origin[a], hi = r.origin[a] + r.size[a];
      if (x[a] < lo || x[a] >= hi)
        w.fail("position", "lies outside the domain along " + std::string(1, "xyz"[a]) + " ([" + num(lo) +
                               ", " + num(hi) + ") m)");
      if (!r.periodic[a] && (x[a] - p.radius() < lo || x[a] + p.radius() > hi))
        w.fail("position", "the sphere cuts the wall at the " + std::string(1, "xyz"[a]) + " face");
      if (r.periodic[a] && 4 * p.radius() > r.size[a])
        w.fail("radius", "exceeds a quarter of the periodic box along " + std::string(1, "xyz"[a]) +
                             " (a pair must touch through one periodic image only)");
    }
    for (const auto& [pt, nrm] : planes) {
      const double dist = (x[0] - pt[0]) * nrm[0] + (x[1] - pt[1]) * nrm[1] + (x[2] - pt[2]) * nrm[2];
      if (dist < p.radius()) w.fail("position", "the sphere cuts (or lies behind) a particles.wall plane");
    }
    if (r.has_fluid && 2 * p.radius() / r.fluid.dx < 4)
      w.fail("radius", "the particle is " + num(2 * p.radius() / r.fluid.dx) +
                           " cells across; resolved coupling needs at least 4 cells per diameter");
    ids.push_back(id);
    st->add_id(id);
    st->add_radius(p.radius());
    for (double c : x) st->add_position(c);
    for (double c : arr(p.velocity())) st->add_velocity(c);
    for (double c : arr(p.angular_velocity())) st->add_angular_velocity(c);
    d.add_density(p.density());
    d.add_kind(int(p.kind()));
    const double m = p.density() * 4.0 / 3.0 * std::numbers::pi * std::pow(p.radius(), 3);
    extent.min_mass = std::min(extent.min_mass, m);
    if (r.has_fluid)
      r.min_density_ratio = r.min_density_ratio > 0 ? std::min(r.min_density_ratio, p.density() / r.fluid.rho0)
                                                    : p.density() / r.fluid.rho0;
    extent.max_radius = std::max(extent.max_radius, p.radius());
    extent.min_radius = std::min(extent.min_radius, p.radius());
  }
  std::vector<std::int64_t> sorted = ids;
  std::sort(sorted.begin(), sorted.end());
  auto dup = std::adjacent_find(sorted.begin(), sorted.end());
  if (dup != sorted.end()) {
    const int at = int(std::find(ids.begin(), ids.end(), *dup) - ids.begin());
    const int again = int(std::find(ids.begin() + at + 1, ids.end(), *dup) - ids.begin());
    wp.child("particle", again).fail("id", "duplicates the id " + std::to_string(*dup) + " of particle[" +
                                               std::to_string(at) + "]");
  }
  return extent;
}

// Overlap check with a grid of cells of the largest diameter (minimum image on periodic axes).
void refuse_overlaps(const Where& wp, const ResolvedScene& r, double max_radius) {
  const auto* st = &r.dem.particles();
  const int np = st->id_size();
  const double cell = 2 * max_radius;
  std::array<int, 3> nc{};
  for (int a = 0; a < 3; ++a) nc[a] = int(std::clamp(r.size[a] / cell, 1.0, 1024.0));  // clamped in double
  std::unordered_multimap<long long, int> grid;
  auto key = [&](int i, int j, int k) { return (long long)i + 1024LL * ((long long)j + 1024LL * k); };
  auto pos = [&](int i, int a) { return st->position(3 * i + a); };
  auto cell_of = [&](int i, int a) {
    return int(std::clamp((pos(i, a) - r.origin[a]) / r.size[a] * nc[a], 0.0, nc[a] - 1.0));
  };
  for (int i = 0; i < np; ++i) grid.emplace(key(cell_of(i, 0), cell_of(i, 1), cell_of(i, 2)), i);
  for (int i = 0; i < np; ++i) {
    std::array<int, 3> c{cell_of(i, 0), cell_of(i, 1), cell_of(i, 2)};
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dxc = -1; dxc <= 1; ++dxc) {
          std::array<int, 3> q{c[0] + dxc, c[1] + dy, c[2] + dz};
          bool skip = false;
          for (int a = 0; a < 3; ++a) {
            if (q[a] < 0 || q[a] >= nc[a]) {
              if (!r.periodic[a]) skip = true;
              q[a] = (q[a] + nc[a]) % nc[a];
            }
          }
          if (skip) continue;
          auto range = grid.equal_range(key(q[0], q[1], q[2]));
          for (auto it = range.first; it != range.second; ++it) {
            const int j = it->second;
            if (j <= i) continue;
            double d2 = 0;
            for (int a = 0; a < 3; ++a) {
              double dd = pos(i, a) - pos(j, a);
              if (r.periodic[a]) dd -= r.size[a] * std::round(dd / r.size[a]);
              d2 += dd * dd;
            }
            const double rr = st->radius(i) + st->radius(j);
            if (d2 < rr * rr * (1 - 1e-12))
              wp.child("particle", j).fail("position", "overlaps particle[" + std::to_string(i) + "] (gap " +
                                                           num(std::sqrt(d2) - rr) + " m)");
          }
        }
  }
}

// Stability of the DEM step against the contact time sqrt(m / k_N) (physics.md section 4).
void check_dem_step(const Where& wp, const ParticleExtent& extent, ResolvedScene& r) {
  const auto& d = r.dem;
  const bool linear = d.contact_model() == "linear";
  // Hertz/JKR: k_N = (4/3) E* a at the JKR zero-load radius a0 of the smallest pair, or at
  // a = R*/10 (an overlap of 1 % of R*) without adhesion, whichever is larger.
  double k_n = linear ? d.normal_stiffness() : 0;
  if (!linear) {
    const double e_star = d.youngs_modulus() / (2 * (1 - d.poisson_ratio() * d.poisson_ratio()));
    const double r_star = 0.5 * extent.min_radius;
    const double a0 = std::cbrt(9 * std::numbers::pi * d.surface_energy() * r_star * r_star / e_star);
    k_n = 4.0 / 3.0 * e_star * std::max(a0, 0.1 * r_star);
  }
  r.dem_contact_time = std::sqrt(extent.min_mass / k_n);
  const double sub = r.dt / r.dem_substeps;
  if (sub > r.dem_contact_time / 5)
    wp.fail(linear ? "normal_stiffness" : "youngs_modulus",
            "the DEM step dt/" + std::to_string(r.dem_substeps) + " = " + num(sub) +
                " s exceeds a fifth of the contact time sqrt(m_min/k_N) = " + num(r.dem_contact_time) +
                " s; lower the stiffness, or raise time.dem_substeps");
  if (sub > r.dem_contact_time / 20)
    r.warnings.push_back("DEM step is " + num(sub / r.dem_contact_time) +
                         " of the contact time: contacts resolved by fewer than 20 steps are not accurate");
}

}  // namespace

void resolve_particles(const Where& root, ResolvedScene& r) {
  const sc::Scene& s = r.scene;
  const int np = s.has_particles() ? s.particles().particle_size() : 0;
  r.has_particles = np > 0;
  if (s.has_particles() && np == 0 && s.particles().wall_size() > 0)
    r.warnings.push_back("particles.wall given but no particles: walls ignored");
  if (!r.has_particles) return;
  const Where wp = root.child("particles");
  const sc::Particles& P = s.particles();
  if (r.has_fluid && s.domain().obstacles_size() > 0)
    root.child("domain").fail("obstacles", "particles do not see obstacles in this version; a scene cannot have both");
  resolve_contact(wp, P, r.dem);
  const std::vector<Plane> planes = resolve_walls(wp, P, r);
  const ParticleExtent extent = resolve_particle_list(wp, P, planes, r);
  refuse_overlaps(wp, r, extent.max_radius);
  check_dem_step(wp, extent, r);
}

}  // namespace coord
