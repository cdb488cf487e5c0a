// Scene sections: the domain (box, periodicity, gravity) and its obstacles.
#include <algorithm>
#include <cmath>

#include "fluid/fluid.hpp"
#include "geometry/solid_cells.hpp"
#include "scene_sections.hpp"

namespace coord {

namespace sc = lbmdem::scene;

void resolve_domain(const Where& root, ResolvedScene& r) {
  const sc::Scene& s = r.scene;
  if (!s.has_domain()) root.fail("domain", "missing (required): the simulation box");
  const Where wd = root.child("domain");
  if (!s.domain().has_size()) wd.fail("size", "missing (required): edge lengths of the box [m]");
  require_finite(wd, "origin", s.domain().origin());
  require_finite(wd, "size", s.domain().size());
  r.origin = arr(s.domain().origin());
  r.size = arr(s.domain().size());
  for (int a = 0; a < 3; ++a)
    if (r.size[a] <= 0) wd.child("size").fail(kAxis[a], "must be > 0 m, got " + num(r.size[a]));
  // The upper corner origin + size (the DEM's box, the walls, the particles' range): finite, and
  // far enough from 0 for double precision to keep the box's size there (to 1e-6 of it).
  for (int a = 0; a < 3; ++a) {
    const double hi = r.origin[a] + r.size[a];
    const bool origin_larger = std::abs(r.origin[a]) > r.size[a];
    const Where w = wd.child(origin_larger ? "origin" : "size");
    if (!std::isfinite(hi))
      w.fail(kAxis[a], "gives the box's upper corner origin + size = " + num(hi) +
                           " m, beyond the largest double (1.8e308): move the origin nearer 0");
    if (std::abs((hi - r.origin[a]) - r.size[a]) > 1e-6 * r.size[a])
      wd.child("origin").fail(kAxis[a], "is " + num(r.origin[a]) + " m, so far from 0 that the box's size " +
                                            num(r.size[a]) + " m is lost in rounding there (origin + size - origin = " +
                                            num(hi - r.origin[a]) + " m): move the origin nearer 0");
  }
  r.periodic = {s.domain().periodic_x(), s.domain().periodic_y(), s.domain().periodic_z()};
  require_finite(root, "gravity", s.gravity());
  r.gravity = arr(s.gravity());
}

namespace {

// A point of a half-space's plane in cells of the lattice, for fluid::mark_solid_halfspace:
// (p - origin) / dx, unless that overflows (a point some 1e308 cells from the origin, which a
// box corner may be: it bounds nothing on that side). Then the point of the plane nearest the
// origin: its offset p . n - origin . n along the unit normal n, from dot products scaled by 1/4
// (no partial sum can overflow then, |p . n| <= |p|), and held within 1e299 cells (a plane that
// far leaves every cell on the same side: the same cells).
std::array<double, 3> plane_point_in_cells(const std::array<double, 3>& p, const std::array<double, 3>& normal,
                                           const ResolvedScene& r) {
  const double dx = r.fluid.dx;
  std::array<double, 3> c;
  for (int a = 0; a < 3; ++a) c[a] = (p[a] - r.origin[a]) / dx;
  if (std::isfinite(c[0]) && std::isfinite(c[1]) && std::isfinite(c[2])) return c;
  // The unit normal as mark_solid_halfspace forms it: by the largest component, then the length.
  const double largest = std::max({std::abs(normal[0]), std::abs(normal[1]), std::abs(normal[2])});
  std::array<double, 3> n;
  for (int a = 0; a < 3; ++a) n[a] = normal[a] / largest;
  const double length = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
  for (double& v : n) v /= length;
  double quarter = 0;  // (p - origin) . n / 4
  for (int a = 0; a < 3; ++a) quarter += 0.25 * p[a] * n[a];
  for (int a = 0; a < 3; ++a) quarter -= 0.25 * r.origin[a] * n[a];
  constexpr double kFar = 1e299;  // cells
  const double offset = 4 * std::clamp(quarter / dx, -kFar, kFar);
  for (int a = 0; a < 3; ++a) c[a] = offset * n[a];
  return c;
}

}  // namespace

// Marks the obstacles' cells in r.fluid.solid (the lattice is resolved already).
void resolve_obstacles(const Where& root, ResolvedScene& r) {
  const sc::Scene& s = r.scene;
  const Where wd = root.child("domain");
  FluidLattice& f = r.fluid;
  for (int i = 0; i < s.domain().obstacles_size(); ++i) {
    const auto& ob = s.domain().obstacles(i);
    const Where wo = wd.child("obstacles", i);
    if (f.solid.empty()) f.solid.assign(std::size_t(f.cells()), 0);
    auto to_cells = [&](const sc::Vec3& p) {
      std::array<double, 3> c = arr(p);
      for (int a = 0; a < 3; ++a) c[a] = (c[a] - r.origin[a]) / f.dx;
      return c;
    };
    if (ob.has_box()) {
      require_finite(wo.child("box"), "lo", ob.box().lo());
      require_finite(wo.child("box"), "hi", ob.box().hi());
      const auto lo = arr(ob.box().lo()), hi = arr(ob.box().hi());
      for (int a = 0; a < 3; ++a)
        if (!(hi[a] > lo[a])) wo.child("box").fail("hi", "must exceed lo in every component");
      fluid::mark_solid_box(f.solid, f.nx, f.ny, f.nz, to_cells(ob.box().lo()), to_cells(ob.box().hi()));
    } else if (ob.has_half_space()) {
      require_finite(wo.child("half_space"), "point", ob.half_space().point());
      require_finite(wo.child("half_space"), "normal", ob.half_space().normal());
      const auto nrm = arr(ob.half_space().normal());
      if (std::hypot(nrm[0], nrm[1], nrm[2]) == 0) wo.child("half_space").fail("normal", "must not be zero");
      fluid::mark_solid_halfspace(f.solid, f.nx, f.ny, f.nz, plane_point_in_cells(arr(ob.half_space().point()), nrm, r),
                                  nrm);
    } else {
      wo.fail_here("an obstacle needs a shape: box { } or half_space { }");
    }
  }
  const bool smooth = s.fluid().smooth_walls();
  if (smooth && r.surfaces.empty())
    root.child("fluid").fail("smooth_walls", "needs walls of the geometry section (geometry.surface) to smooth");
  if (!r.surfaces.empty()) {
    if (f.solid.empty()) f.solid.assign(std::size_t(f.cells()), 0);
    const std::vector<std::uint8_t> obstacles = f.solid;
    const geom::Vec3 origin(r.origin[0], r.origin[1], r.origin[2]);
    geom::mark_solid_surfaces(f.solid, f.nx, f.ny, f.nz, origin, f.dx, r.surfaces, r.periodic);
    if (smooth) {  // the cut cells are fluid with their solid share, unless an obstacle fills them
      constexpr int kPoints = 8;
      for (const geom::CellFraction& c :
           geom::cut_cell_fractions(f.nx, f.ny, f.nz, origin, f.dx, r.surfaces, r.periodic, kPoints)) {
        if (obstacles[std::size_t(c.cell)]) continue;
        f.solid[std::size_t(c.cell)] = 0;
        if (c.solid <= 0) continue;
        f.wall_cells.push_back(c.cell);
        f.wall_fraction.push_back(c.solid);
      }
    }
  }
  if (!f.solid.empty() && std::all_of(f.solid.begin(), f.solid.end(), [](auto v) { return v != 0; }))
    wd.fail("obstacles", r.surfaces.empty() ? "fill the whole box: no fluid cell is left"
                                            : "and the geometry's surfaces fill the whole box: no fluid cell is left");
}

}  // namespace coord
