// Scene section: particles.fill, particles placed at random (particle_fill.hpp) and appended to
// the scene's particle list, where the particle checks see them like listed ones.
#include <algorithm>
#include <cmath>
#include <numbers>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "particle_fill.hpp"
#include "scene_sections.hpp"

namespace coord {

namespace sc = lbmdem::scene;

namespace {

RadiusRule radius_rule(const Where& wf, const sc::Fill& f) {
  RadiusRule rule;
  switch (f.size_case()) {
    case sc::Fill::kRadius:
      require_positive(wf, "radius", true, f.radius(), "m");
      rule.radius = f.radius();
      break;
    case sc::Fill::kUniformRadius: {
      const Where wu = wf.child("uniform_radius");
      const auto& u = f.uniform_radius();
      require_positive(wu, "min", u.has_min(), u.min(), "m");
      require_positive(wu, "max", u.has_max(), u.max(), "m");
      if (u.max() < u.min()) wu.fail("max", "must be >= min (" + num(u.min()) + " m), got " + num(u.max()));
      rule.kind = RadiusRule::kUniform;
      rule.min = u.min(), rule.max = u.max();
      break;
    }
    case sc::Fill::kLognormalRadius: {
      const Where wl = wf.child("lognormal_radius");
      const auto& l = f.lognormal_radius();
      require_positive(wl, "median", l.has_median(), l.median(), "m");
      if (!l.has_sigma()) wl.fail("sigma", "missing (required): the standard deviation of ln(radius)");
      if (!std::isfinite(l.sigma()) || l.sigma() < 0 || l.sigma() > 3)
        wl.fail("sigma", "must be in [0, 3], got " + num(l.sigma()));
      require_positive(wl, "min", l.has_min(), l.min(), "m");
      require_positive(wl, "max", l.has_max(), l.max(), "m");
      if (l.min() > l.median()) wl.fail("min", "must be <= median (" + num(l.median()) + " m)");
      if (l.max() < l.median()) wl.fail("max", "must be >= median (" + num(l.median()) + " m)");
      rule.kind = RadiusRule::kLogNormal;
      rule.radius = l.median(), rule.sigma = l.sigma(), rule.min = l.min(), rule.max = l.max();
      break;
    }
    case sc::Fill::SIZE_NOT_SET:
      wf.fail_here("has no size: give radius, uniform_radius or lognormal_radius");
  }
  return rule;
}

// The region of the centres: [lo, hi) of the fill inside the box.
void region(const Where& wf, const sc::Fill& f, const ResolvedScene& r, FillSpace& s) {
  for (int a = 0; a < 3; ++a) {
    s.lo[a] = r.origin[a];
    s.hi[a] = r.origin[a] + r.size[a];
  }
  if (f.has_lo()) {
    require_finite(wf, "lo", f.lo());
    s.lo = arr(f.lo());
  }
  if (f.has_hi()) {
    require_finite(wf, "hi", f.hi());
    s.hi = arr(f.hi());
  }
  for (int a = 0; a < 3; ++a) {
    const double blo = r.origin[a], bhi = r.origin[a] + r.size[a];
    if (!(s.hi[a] > s.lo[a]))
      wf.fail("hi", std::string("must exceed lo along ") + kAxis[a] + " (" + num(s.lo[a]) + " m), got " + num(s.hi[a]));
    if (s.lo[a] < blo || s.hi[a] > bhi)
      wf.fail(s.lo[a] < blo ? "lo" : "hi", std::string("lies outside the domain along ") + kAxis[a] + " ([" +
                                               num(blo) + ", " + num(bhi) + "] m)");
  }
}

// The fluid volume of the region: its cells (centre inside) that are not solid; without a fluid
// the region's volume.
double fluid_volume(const FillSpace& s, const ResolvedScene& r) {
  if (!r.has_fluid) return (s.hi[0] - s.lo[0]) * (s.hi[1] - s.lo[1]) * (s.hi[2] - s.lo[2]);
  const auto& f = r.fluid;
  const std::array<int, 3> n{f.nx, f.ny, f.nz};
  std::array<int, 3> c0{}, c1{};
  for (int a = 0; a < 3; ++a) {  // cells whose centre origin + (c + 1/2) dx lies in [lo, hi)
    c0[a] = std::clamp(int(std::ceil((s.lo[a] - r.origin[a]) / f.dx - 0.5)), 0, n[a]);
    c1[a] = std::clamp(int(std::ceil((s.hi[a] - r.origin[a]) / f.dx - 0.5)), 0, n[a]);
  }
  std::int64_t cells = 0;
  for (int z = c0[2]; z < c1[2]; ++z)
    for (int y = c0[1]; y < c1[1]; ++y)
      for (int x = c0[0]; x < c1[0]; ++x)
        cells += f.solid.empty() || !f.solid[(std::size_t(z) * n[1] + y) * n[0] + x];
  return double(cells) * f.dx * f.dx * f.dx;
}

}  // namespace

void resolve_fills(const Where& wp, const PlaneList& planes, ResolvedScene& r) {
  sc::Particles& P = *r.scene.mutable_particles();
  r.listed_particles = P.particle_size();
  if (P.fill_size() == 0) return;
  std::int64_t next_id = 0;
  std::vector<Sphere> existing;
  for (int i = 0; i < P.particle_size(); ++i) {
    const auto& p = P.particle(i);
    next_id = std::max(next_id, (p.has_id() ? p.id() : i) + 1);
    if (p.has_position() && std::isfinite(p.radius()) && p.radius() > 0) existing.push_back({arr(p.position()), p.radius()});
  }
  double reach = 0;  // the largest sphere (grown by its gap) a surface must clear
  for (const auto& p : P.particle()) reach = std::max(reach, std::isfinite(p.radius()) ? p.radius() : 0.0);
  for (int k = 0; k < P.fill_size(); ++k) {
    const sc::Fill& f = P.fill(k);  // stays valid: the particles added below are another field
    const Where wf = wp.child("fill", k);
    const RadiusRule rule = radius_rule(wf, f);
    require_positive(wf, "density", f.has_density(), f.density(), "kg/m^3");
    require_finite(wf, "velocity", f.velocity());
    const double smallest = rule.kind == RadiusRule::kFixed ? rule.radius : rule.min;
    if (r.has_fluid && 2 * smallest / r.fluid.dx < 4)
      wf.fail(rule.kind == RadiusRule::kFixed ? "radius" : "size",
              "a particle of radius " + num(smallest) + " m is " + num(2 * smallest / r.fluid.dx) +
                  " cells across; resolved coupling needs at least 4 cells per diameter");
    FillSpace space;
    space.origin = r.origin;
    space.size = r.size;
    space.periodic = r.particle_periodic;
    region(wf, f, r, space);
    if (f.has_min_gap() && (!std::isfinite(f.min_gap()) || f.min_gap() < 0))
      wf.fail("min_gap", "must be >= 0 m, got " + num(f.min_gap()));
    space.gap = f.min_gap();
    const double volume = fluid_volume(space, r);
    std::int64_t count = -1;
    double target = 0;
    switch (f.amount_case()) {
      case sc::Fill::kCount:
        if (f.count() < 1 || f.count() > 10000000) wf.fail("count", "must be in [1, 1e7], got " + std::to_string(f.count()));
        count = f.count();
        break;
      case sc::Fill::kVolumeFraction:
        if (!(f.volume_fraction() > 0 && f.volume_fraction() <= 0.4))
          wf.fail("volume_fraction", "must be in (0, 0.4] (random placement jams near 0.38), got " +
                                         num(f.volume_fraction()));
        if (!(volume > 0)) wf.fail_here("its region holds no fluid cell: nothing to fill");
        target = f.volume_fraction() * volume;
        break;
      case sc::Fill::AMOUNT_NOT_SET:
        wf.fail_here("has no amount: give count or volume_fraction");
    }
    FillRandom random(f.has_seed() ? f.seed() : 1);
    std::vector<double> radii;
    try {
      radii = draw_radii(random, rule, count, target);
    } catch (const std::runtime_error& e) {
      wf.fail("lognormal_radius", e.what());
    }
    if (radii.empty())
      wf.fail("volume_fraction", num(f.volume_fraction()) + " of " + num(volume) +
                                     " m^3 is less than half a particle: no particle placed");
    if (radii.size() > 10000000) wf.fail("volume_fraction", "asks for more than 1e7 particles");
    reach = std::max(reach, radii.front() + space.gap);
    std::optional<SurfaceClearance> clearance;
    if (!r.surfaces.empty() || !r.obstacle_surfaces.empty()) clearance.emplace(r, reach);
    space.clear = [&](const std::array<double, 3>& x, double rad) {
      return !sphere_obstructed(r, planes, clearance ? &*clearance : nullptr, x, rad);
    };
    const FillResult placed = place_spheres(random, space, radii, existing);
    double placed_volume = 0;
    for (const Sphere& sp : placed.placed) placed_volume += (4.0 / 3.0) * std::numbers::pi * sp.r * sp.r * sp.r;
    if (placed.placed.size() < radii.size()) {
      std::ostringstream m;
      m << "placed only " << placed.placed.size() << " of " << radii.size() << " particles (volume fraction "
        << num(placed_volume / volume) << " of " << num(volume) << " m^3), the next one (radius "
        << num(radii[placed.placed.size()]) << " m) finding no place in " << kFillDrawsPerParticle
        << " draws: lower volume_fraction, count or min_gap, or enlarge the region";
      wf.fail_here(m.str());
    }
    for (const Sphere& sp : placed.placed) {
      auto* p = P.add_particle();
      p->set_id(next_id++);
      p->set_radius(sp.r);
      p->set_density(f.density());
      p->mutable_position()->set_x(sp.x[0]);
      p->mutable_position()->set_y(sp.x[1]);
      p->mutable_position()->set_z(sp.x[2]);
      *p->mutable_velocity() = f.velocity();
      r.filled_by.push_back(k);
      existing.push_back(sp);
    }
    std::ostringstream note;
    note << "fill[" << k << "]: " << placed.placed.size() << " particles, volume fraction " << num(placed_volume / volume)
         << " of " << num(volume) << " m^3 (" << placed.draws << " draws)";
    r.fill_notes.push_back(note.str());
  }
}

}  // namespace coord
