// Scene section: the geometry. Surfaces read from STL files or generated (the paper's channel),
// checked (valid triangles, inside the box, unique names); the obstacle boxes as surfaces for
// the particles. The fluid's view (solid cells) is resolve_obstacles' (scene_domain.cpp), the
// particles' (DEM surfaces and planes) resolve_particles'.
#include <filesystem>
#include <set>

#include "geometry/channel.hpp"
#include "geometry/closest_point.hpp"
#include "geometry/stl.hpp"
#include "scene_sections.hpp"

namespace coord {

namespace sc = lbmdem::scene;

namespace {

// A path in the scene relative to the scene file's directory (the working directory for the
// embedded default scene).
std::string beside_scene(const ResolvedScene& r, const std::string& path) {
  const std::filesystem::path p(path);
  if (p.is_absolute() || r.file.empty() || r.file.front() == '<') return path;
  return (std::filesystem::path(r.file).parent_path() / p).string();
}

geom::Surface read_stl_surface(const Where& w, const sc::StlSurface& stl, const std::string& name,
                               const ResolvedScene& r) {
  const Where ws = w.child("stl");
  if (stl.path().empty()) ws.fail("path", "missing (required): the STL file");
  geom::StlTransform t;
  if (stl.has_scale()) {
    if (!std::isfinite(stl.scale()) || stl.scale() <= 0) ws.fail("scale", "must be > 0 (m per file unit)");
    t.scale = stl.scale();
  }
  require_finite(ws, "offset", stl.offset());
  t.offset = geom::Vec3(stl.offset().x(), stl.offset().y(), stl.offset().z());
  try {
    return geom::read_stl(beside_scene(r, stl.path()), name, t);
  } catch (const geom::GeometryError& e) {
    ws.fail("path", e.what());
  }
}

std::vector<geom::Surface> channel_surfaces(const Where& w, const sc::ChannelSurface& ch, const std::string& name,
                                            const ResolvedScene& r) {
  const Where wc = w.child("channel");
  require_positive(wc, "aperture", ch.has_aperture(), ch.aperture(), "m");
  if (!ch.has_open_angle()) wc.fail("open_angle", "missing (required), in degrees (180: a straight slot)");
  if (!r.periodic[0]) wc.fail_here("the channel runs along x and repeats with the box: domain.periodic_x must be true");
  geom::ChannelSpec spec;
  spec.aperture = ch.aperture();
  spec.period = r.size[0];
  spec.width = r.size[1];
  spec.open_angle_deg = ch.open_angle();
  spec.origin = geom::Vec3(r.origin[0], r.origin[1], r.origin[2]);
  geom::Channel c;
  try {
    c = geom::make_channel(spec);
  } catch (const std::invalid_argument& e) {
    wc.fail("open_angle", e.what());
  }
  if (c.box_size.z() > r.size[2] * (1 + 1e-12))
    wc.fail_here("needs a box " + num(c.box_size.z()) +
                 " m high in z (the profile and an aperture of solid above "
                 "and below); domain.size.z is " +
                 num(r.size[2]) + " m");
  // Centred in z.
  spec.origin.z() += 0.5 * (r.size[2] - c.box_size.z());
  c = geom::make_channel(spec);
  std::vector<geom::Surface> out;
  for (geom::Surface& s : c.walls) {
    s.name = name + "." + s.name;
    out.push_back(std::move(s));
  }
  return out;
}

// The surface lies in the box (to 1e-9 of its size: rounding of generated or scaled corners).
void require_inside_box(const Where& w, const geom::Surface& s, const ResolvedScene& r) {
  const auto [lo, hi] = geom::bounds(s);
  for (int a = 0; a < 3; ++a) {
    const double slack = 1e-9 * r.size[a];
    if (lo[a] < r.origin[a] - slack || hi[a] > r.origin[a] + r.size[a] + slack)
      w.fail_here("surface '" + s.name + "' reaches " + kAxis[a] + " = [" + num(lo[a]) + ", " + num(hi[a]) +
                  "] m, outside the domain box [" + num(r.origin[a]) + ", " + num(r.origin[a] + r.size[a]) + "] m");
  }
}

}  // namespace

void resolve_geometry(const Where& root, ResolvedScene& r) {
  const sc::Scene& s = r.scene;
  const Where wg = root.child("geometry");
  std::set<std::string> names;
  for (int i = 0; i < s.geometry().surface_size(); ++i) {
    const sc::Surface& g = s.geometry().surface(i);
    const Where w = wg.child("surface", i);
    const std::string name = g.name().empty() ? "surface" + std::to_string(i) : g.name();
    if (g.has_surface_energy() && !(g.surface_energy() >= 0 && g.surface_energy() <= 1))
      w.fail("surface_energy", "must be in [0, 1] J/m^2, got " + num(g.surface_energy()));
    std::vector<geom::Surface> made;
    if (g.has_stl()) {
      made.push_back(read_stl_surface(w, g.stl(), name, r));
    } else if (g.has_channel()) {
      made = channel_surfaces(w, g.channel(), name, r);
    } else {
      w.fail_here("a surface needs a shape: stl { path: ... } or channel { ... }");
    }
    for (geom::Surface& m : made) {
      if (!names.insert(m.name).second) w.fail("name", "'" + m.name + "' names another surface too");
      if (const auto problem = geom::surface_problem(m)) w.fail_here("surface '" + m.name + "': " + *problem);
      require_inside_box(w, m, r);
      m.adhesive = !g.non_adhesive();
      if (g.has_surface_energy()) m.surface_energy = g.surface_energy();
      r.surfaces.push_back(std::move(m));
    }
  }
}

}  // namespace coord

namespace coord {

SurfaceClearance::SurfaceClearance(const ResolvedScene& r, double max_radius) {
  const double largest = std::max({r.size[0], r.size[1], r.size[2]});
  const double cell = std::max(2 * max_radius, largest / 64);
  for (int a = 0; a < 3; ++a) {
    lo_[a] = r.origin[a];
    cells_[a] = std::max(1, static_cast<int>(std::floor(r.size[a] / cell)));
    inv_cell_[a] = cells_[a] / r.size[a];
  }
  bins_.resize(std::size_t(cells_[0]) * cells_[1] * cells_[2]);
  auto clamp_cell = [&](double x, int a) {
    return std::clamp(static_cast<int>(std::floor((x - lo_[a]) * inv_cell_[a])), 0, cells_[a] - 1);
  };
  for (const auto* list : {&r.surfaces, &r.obstacle_surfaces})
    for (const geom::Surface& s : *list)
      for (std::uint32_t t = 0; t < s.triangles.size(); ++t) {
        std::array<int, 3> c0, c1;
        for (int a = 0; a < 3; ++a) {
          double lo = s.vertices[s.triangles[t][0]][a], hi = lo;
          for (const std::uint32_t v : s.triangles[t])
            lo = std::min(lo, s.vertices[v][a]), hi = std::max(hi, s.vertices[v][a]);
          c0[a] = clamp_cell(lo, a);
          c1[a] = clamp_cell(hi, a);
        }
        for (int z = c0[2]; z <= c1[2]; ++z)
          for (int y = c0[1]; y <= c1[1]; ++y)
            for (int x = c0[0]; x <= c1[0]; ++x)
              bins_[(std::size_t(z) * cells_[1] + y) * cells_[0] + x].push_back({&s, t});
      }
}

std::optional<std::string> SurfaceClearance::cut(const std::array<double, 3>& x, double radius) const {
  std::array<int, 3> c0, c1;
  for (int a = 0; a < 3; ++a) {
    c0[a] = std::clamp(static_cast<int>(std::floor((x[a] - radius - lo_[a]) * inv_cell_[a])), 0, cells_[a] - 1);
    c1[a] = std::clamp(static_cast<int>(std::floor((x[a] + radius - lo_[a]) * inv_cell_[a])), 0, cells_[a] - 1);
  }
  const geom::Vec3 p(x[0], x[1], x[2]);
  for (int z = c0[2]; z <= c1[2]; ++z)
    for (int y = c0[1]; y <= c1[1]; ++y)
      for (int xx = c0[0]; xx <= c1[0]; ++xx)
        for (const Entry& e : bins_[(std::size_t(z) * cells_[1] + y) * cells_[0] + xx]) {
          const geom::Triangle& t = e.surface->triangles[e.triangle];
          const auto& v = e.surface->vertices;
          const double d = (p - geom::closest_point_on_triangle(p, v[t[0]], v[t[1]], v[t[2]]).point).norm();
          if (d < radius)
            return "surface '" + e.surface->name + "' (triangle " + std::to_string(e.triangle) + ", " + num(d) +
                   " m from the centre)";
        }
  return std::nullopt;
}

}  // namespace coord
