// Scene section: the particles (contact model and parameters, walls, the particle list, the DEM
// step against the contact time), resolved into the DEM server's setup message.
#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>
#include <optional>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include "dem/contact_params.hpp"
#include "dem/dem.hpp"
#include "dem_service.hpp"
#include "scene_sections.hpp"
#include "stability.hpp"

namespace coord {

namespace sc = lbmdem::scene;

namespace {

using Plane = PlaneList::value_type;  // point, unit normal

// What the later checks use of each particle: its mass as the DEM computes it [kg].
struct ParticleList {
  std::vector<double> mass;
};

bool is_adhesive(std::string_view model) {
  for (const dem::ContactModelInfo& m : dem::DemSystem::available_contact_models())
    if (m.name == model) return m.adhesive;
  return false;
}

// The parameter that sets the model's stiffness: its required one (normal_stiffness, youngs_modulus).
std::string stiffness_parameter(std::string_view model) {
  for (const dem::ContactParamInfo& p : dem::kContactParams)
    if (p.group == dem::ParamGroup::kStiffness && p.read_by(model) && p.required()) return std::string(p.name);
  return "contact_model";
}

// The DEM model's name of a scene contact_model: the enum value's name in lower case with '-'
// for '_' (HERTZ_MINDLIN: "hertz-mindlin"); unspecified is linear (scene.proto).
std::string dem_model_name(sc::Particles::ContactModel model) {
  if (model == sc::Particles::CONTACT_MODEL_UNSPECIFIED) return std::string(dem::kLinear);
  std::string name = sc::Particles::ContactModel_Name(model);
  for (char& c : name) c = c == '_' ? '-' : char(std::tolower(static_cast<unsigned char>(c)));
  return name;
}

bool given(const sc::Particles& P, std::string_view field) {
  return P.GetReflection()->HasField(P, P.GetDescriptor()->FindFieldByName(std::string(field)));
}

// The contact parameters of one group (dem/contact_params.hpp): those the model reads are
// checked against their range (or taken at their default) and set in the DEM setup under the
// same name; those it does not read are refused when given: first those of the material a model
// lacks (linear: E, nu, gamma), then the others, each in the table's order.
void resolve_contact_group(const Where& wp, const sc::Particles& P, dem::ParamGroup group,
                           lbmdem::coupling::DemSetup& d) {
  const std::string& model = d.contact_model();
  const std::size_t m = std::size_t(std::find(dem::kContactModelNames.begin(), dem::kContactModelNames.end(), model) -
                                    dem::kContactModelNames.begin());
  if (m >= dem::kContactModelCount) wp.fail("contact_model", "has no DEM model '" + model + "'");
  for (const dem::ContactParamInfo& p : dem::kContactParams) {
    if (p.group != group || !p.read_by(model)) continue;
    const std::string name(p.name);
    const bool has = given(P, name);
    if (!has && p.required())
      wp.fail(name.c_str(), "missing (required)" + (p.unit.empty() ? std::string() : ", in " + std::string(p.unit)));
    if (!has && !p.default_value) continue;  // a default rule: the DEM applies it
    const double v = has ? P.GetReflection()->GetDouble(P, P.GetDescriptor()->FindFieldByName(name)) : *p.default_value;
    if (!p.range.contains(v)) wp.fail(name.c_str(), "must be " + p.range.text(p.unit) + ", got " + num(v));
    if (p.member) d.GetReflection()->SetDouble(&d, d.GetDescriptor()->FindFieldByName(name), v);
  }
  for (const bool no_material : {true, false})
    for (const dem::ContactParamInfo& p : dem::kContactParams)
      if (p.group == group && !p.read_by(model) && (p.refusal[m] == dem::refusal_text::kNoMaterial) == no_material &&
          given(P, p.name))
        wp.fail(std::string(p.name).c_str(), std::string(p.refusal[m]));
}

// The contact model and its parameters: stiffness, adhesion (and the non-adhesive faces, which
// only an adhesive model has), then damping and friction.
void resolve_contact(const Where& wp, const sc::Particles& P, lbmdem::coupling::DemSetup& d) {
  if (!sc::Particles::ContactModel_IsValid(P.contact_model()))
    wp.fail("contact_model",
            "has no value " + std::to_string(P.contact_model()) + ": use LINEAR, HERTZ_MINDLIN or JKR");
  d.set_contact_model(dem_model_name(P.contact_model()));
  resolve_contact_group(wp, P, dem::ParamGroup::kStiffness, d);
  resolve_contact_group(wp, P, dem::ParamGroup::kAdhesion, d);
  if (!is_adhesive(d.contact_model()) && P.non_adhesive_walls_size() > 0)
    wp.fail("non_adhesive_walls", std::string(dem::refusal_text::kNotAdhesive));
  resolve_contact_group(wp, P, dem::ParamGroup::kDissipation, d);
  // The constants the model derives from them (effective moduli, the linear damping ratio).
  if (const auto problem = dem::contact_params_problem(d.contact_model(), dem_service::contact_params(d)))
    wp.fail(problem->field.c_str(), problem->what);
}

// A wall's or obstacle's own surface energy: in [0, 1] J/m^2, and only for adhesive models.
void own_adhesion(const Where& w, bool given, double gamma, const ResolvedScene& r) {
  if (!given) return;
  if (!(gamma >= 0 && gamma <= 1)) w.fail("surface_energy", "must be in [0, 1] J/m^2, got " + num(gamma));
  if (gamma > 0 && !is_adhesive(r.dem.contact_model()))
    w.fail("surface_energy", std::string(dem::refusal_text::kNotAdhesive));
}

// A plane's adhesion for the particles: its own, else particles.wall_surface_energy.
void set_adhesion(const Where& where, lbmdem::coupling::Wall* w, const sc::Particles& P, const sc::Plane& plane,
                  const ResolvedScene& r) {
  own_adhesion(where, plane.has_surface_energy(), plane.surface_energy(), r);
  if (P.has_wall_surface_energy()) w->set_surface_energy(P.wall_surface_energy());
  if (plane.has_surface_energy()) w->set_surface_energy(plane.surface_energy());
  w->set_non_adhesive(plane.non_adhesive());
}

void add_surface(lbmdem::coupling::DemSetup& d, const geom::Surface& s) {
  auto* out = d.add_surfaces();
  out->set_name(s.name);
  for (const geom::Vec3& v : s.vertices)
    for (int k = 0; k < 3; ++k) out->add_vertices(v[k]);
  for (const geom::Triangle& t : s.triangles)
    for (const std::uint32_t v : t) out->add_triangles(v);
  out->set_non_adhesive(!s.adhesive);
  if (s.surface_energy) out->set_surface_energy(*s.surface_energy);
}

// The geometry as the particles meet it: the surfaces, each obstacle box as its 12 triangles and
// each half-space as a plane wall (also returned in `planes`, for the start checks).
void add_geometry(const Where& root, const sc::Particles& P, ResolvedScene& r, std::vector<Plane>& planes) {
  const Where wd = root.child("domain");
  auto& d = r.dem;
  for (const geom::Surface& s : r.surfaces) add_surface(d, s);
  const auto& obstacles = r.scene.domain().obstacles();
  for (int i = 0; i < obstacles.size(); ++i) {
    const auto& ob = obstacles[i];
    if (ob.has_box()) {
      geom::Surface box = geom::box_surface("obstacles[" + std::to_string(i) + "]",
                                            geom::Vec3(ob.box().lo().x(), ob.box().lo().y(), ob.box().lo().z()),
                                            geom::Vec3(ob.box().hi().x(), ob.box().hi().y(), ob.box().hi().z()));
      if (P.has_wall_surface_energy()) box.surface_energy = P.wall_surface_energy();
      own_adhesion(wd.child("obstacles", i).child("box"), ob.box().has_surface_energy(), ob.box().surface_energy(), r);
      if (ob.box().has_surface_energy()) box.surface_energy = ob.box().surface_energy();
      box.adhesive = !ob.box().non_adhesive();
      r.obstacle_surfaces.push_back(box);
      add_surface(d, box);
    } else if (ob.has_half_space()) {
      const auto point = arr(ob.half_space().point()), nrm = arr(ob.half_space().normal());
      const double len = std::hypot(nrm[0], nrm[1], nrm[2]);
      auto* w = d.add_walls();
      set_adhesion(wd.child("obstacles", i).child("half_space"), w, P, ob.half_space(), r);
      std::array<double, 3> unit{};
      for (int k = 0; k < 3; ++k) {
        w->add_point(point[k]);
        unit[k] = nrm[k] / len;
        w->add_normal(unit[k]);
      }
      planes.push_back({point, unit});
    }
  }
}

// The box, clock and buoyancy of the DEM setup; its walls: every closed face of the box (adhesive
// unless listed in non_adhesive_walls), then the scene's extra walls, returned as planes.
std::vector<Plane> resolve_walls(const Where& root, const Where& wp, const sc::Particles& P, ResolvedScene& r) {
  auto& d = r.dem;
  const std::array<bool, 3> own{P.has_periodic_x(), P.has_periodic_y(), P.has_periodic_z()};
  const std::array<bool, 3> value{P.periodic_x(), P.periodic_y(), P.periodic_z()};
  constexpr const char* kField[3] = {"periodic_x", "periodic_y", "periodic_z"};
  for (int a = 0; a < 3; ++a) {
    r.particle_periodic[a] = own[a] ? value[a] : r.periodic[a];
    if (r.particle_periodic[a] && !r.periodic[a])
      wp.fail(kField[a], std::string("is true but the domain is walled along ") + kAxis[a] +
                             ": particles cannot pass through the fluid's wall");
  }
  std::array<std::array<bool, 2>, 3> non_adhesive{};
  for (int i = 0; i < P.non_adhesive_walls_size(); ++i) {
    const std::string& face = P.non_adhesive_walls(i);
    const int axis = face.empty() ? -1 : face[0] - 'x';
    if (axis < 0 || axis > 2 || face.size() > 2 || (face.size() == 2 && face[1] != '-' && face[1] != '+'))
      wp.fail("non_adhesive_walls", "'" + face + "' is not a face: use x-, x+, y-, y+, z-, z+, x, y or z", i);
    if (r.particle_periodic[axis]) wp.fail("non_adhesive_walls", "'" + face + "' is periodic: it has no wall", i);
    if (face.size() == 1 || face[1] == '-') non_adhesive[axis][0] = true;
    if (face.size() == 1 || face[1] == '+') non_adhesive[axis][1] = true;
  }
  for (int a = 0; a < 3; ++a) {
    d.add_domain_lo(r.origin[a]);
    d.add_domain_hi(r.origin[a] + r.size[a]);
    d.add_gravity(r.gravity[a]);
  }
  d.set_periodic_x(r.particle_periodic[0]);
  d.set_periodic_y(r.particle_periodic[1]);
  d.set_periodic_z(r.particle_periodic[2]);
  d.set_fluid_density(r.has_fluid ? r.fluid.rho0 : 0.0);
  d.set_substeps_per_step(r.dem_substeps);
  d.set_substep(r.dt / r.dem_substeps);
  for (int a = 0; a < 3; ++a) {
    if (r.particle_periodic[a]) continue;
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
  add_geometry(root, P, r, planes);
  for (int i = 0; i < P.wall_size(); ++i) {
    require_finite(wp.child("wall", i), "point", P.wall(i).point());
    const auto nrm = arr(P.wall(i).normal());
    const double len = std::hypot(nrm[0], nrm[1], nrm[2]);
    if (!(len > 0) || !std::isfinite(len)) wp.child("wall", i).fail("normal", "must be a non-zero vector");
    auto* w = d.add_walls();
    set_adhesion(wp.child("wall", i), w, P, P.wall(i), r);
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

}  // namespace

std::optional<std::string> sphere_obstructed(const ResolvedScene& r, const PlaneList& planes,
                                             const SurfaceClearance* clearance, const std::array<double, 3>& x,
                                             double radius) {
  for (int a = 0; a < 3; ++a)
    if (!r.particle_periodic[a] && (x[a] - radius < r.origin[a] || x[a] + radius > r.origin[a] + r.size[a]))
      return "the sphere cuts the wall at the " + std::string(1, "xyz"[a]) + " face";
  for (const auto& [pt, nrm] : planes) {
    const double dist = (x[0] - pt[0]) * nrm[0] + (x[1] - pt[1]) * nrm[1] + (x[2] - pt[2]) * nrm[2];
    if (dist < radius) return std::string("the sphere cuts (or lies behind) a particles.wall plane");
  }
  if (clearance)
    if (const auto cut = clearance->cut(x, radius)) return "the sphere cuts " + *cut;
  for (int k = 0; k < r.scene.domain().obstacles_size(); ++k) {
    const auto& ob = r.scene.domain().obstacles(k);
    if (!ob.has_box()) continue;
    const auto lo = arr(ob.box().lo()), hi = arr(ob.box().hi());
    bool inside = true;
    for (int a = 0; a < 3; ++a) inside = inside && x[a] > lo[a] && x[a] < hi[a];
    if (inside) return "lies inside the obstacle box domain.obstacles[" + std::to_string(k) + "]";
  }
  if (r.has_fluid && !r.fluid.solid.empty()) {
    std::array<int, 3> c;
    const std::array<int, 3> n{r.fluid.nx, r.fluid.ny, r.fluid.nz};
    for (int a = 0; a < 3; ++a)
      c[a] = std::clamp(static_cast<int>(std::floor((x[a] - r.origin[a]) / r.fluid.dx)), 0, n[a] - 1);
    if (r.fluid.solid[(std::size_t(c[2]) * n[1] + c[1]) * n[0] + c[0]])
      return "lies inside the solid (its lattice cell (" + std::to_string(c[0]) + ", " + std::to_string(c[1]) + ", " +
             std::to_string(c[2]) + ") is an obstacle's or behind a surface)";
  }
  return std::nullopt;
}

namespace {

// Each particle checked (inside the box, clear of the walls, resolved by the lattice, and every
// quantity the DEM derives from it finite and in range: dem::particle_problem) and added to the
// setup's states; a repeated id refused; the kinetic energy of all of them finite.
ParticleList resolve_particle_list(const Where& root, const Where& wp, const sc::Particles& P,
                                   const std::vector<Plane>& planes, ResolvedScene& r) {
  auto& d = r.dem;
  auto* st = d.mutable_particles();
  ParticleList list;
  dem::DemSetup derived;  // what dem::particle_problem reads of the setup
  derived.gravity = dem::Vec3(r.gravity[0], r.gravity[1], r.gravity[2]);
  derived.fluid_density = d.fluid_density();
  double kinetic_energy = 0;
  std::vector<std::int64_t> ids;
  double max_radius = 0;
  for (const auto& p : P.particle()) max_radius = std::max(max_radius, std::isfinite(p.radius()) ? p.radius() : 0.0);
  std::optional<SurfaceClearance> clearance;
  if (!r.surfaces.empty() || !r.obstacle_surfaces.empty()) clearance.emplace(r, max_radius);
  for (int i = 0; i < P.particle_size(); ++i) {
    const auto& p = P.particle(i);
    const Where w = i < r.listed_particles ? wp.child("particle", i)
                                           : wp.child("fill", r.filled_by[std::size_t(i - r.listed_particles)]);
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
        w.fail("position",
               "lies outside the domain along " + std::string(1, "xyz"[a]) + " ([" + num(lo) + ", " + num(hi) + ") m)");
      if (r.particle_periodic[a] && 4 * p.radius() > r.size[a])
        w.fail("radius", "exceeds a quarter of the periodic box along " + std::string(1, "xyz"[a]) +
                             " (a pair must touch through one periodic image only)");
    }
    if (const auto why = sphere_obstructed(r, planes, clearance ? &*clearance : nullptr, x, p.radius()))
      w.fail("position", *why);
    if (r.has_fluid && 2 * p.radius() / r.fluid.dx < 4)
      w.fail("radius", "the particle is " + num(2 * p.radius() / r.fluid.dx) +
                           " cells across; resolved coupling needs at least 4 cells per diameter");
    dem::ParticleInit init;
    init.id = id;
    init.radius = p.radius();
    init.density = p.density();
    init.position = dem::Vec3(x[0], x[1], x[2]);
    init.velocity = dem::Vec3(p.velocity().x(), p.velocity().y(), p.velocity().z());
    init.angular_velocity = dem::Vec3(p.angular_velocity().x(), p.angular_velocity().y(), p.angular_velocity().z());
    init.motion = static_cast<dem::Motion>(int(p.kind()));  // the same numbering (dem_service)
    if (const auto problem = dem::particle_problem(derived, init)) {
      if (problem->field == "gravity") root.fail("gravity", problem->what + " (particle[" + std::to_string(i) + "])");
      w.fail(problem->field.c_str(), problem->what);
    }
    const double m = init.density * ((4.0 / 3.0) * std::numbers::pi * init.radius * init.radius * init.radius);
    if (p.kind() != sc::Particle::FIXED) {
      kinetic_energy += 0.5 * (m * init.velocity.squaredNorm() +
                               0.4 * m * init.radius * init.radius * init.angular_velocity.squaredNorm());
      if (!std::isfinite(kinetic_energy))
        w.fail(
            m * init.velocity.squaredNorm() >= 0.4 * m * init.radius * init.radius * init.angular_velocity.squaredNorm()
                ? "velocity"
                : "angular_velocity",
            "brings the kinetic energy of the particles up to this one to " + num(kinetic_energy) +
                " J: not a finite number");
    }
    list.mass.push_back(m);
    ids.push_back(id);
    st->add_id(id);
    st->add_radius(p.radius());
    for (double c : x) st->add_position(c);
    for (double c : arr(p.velocity())) st->add_velocity(c);
    for (double c : arr(p.angular_velocity())) st->add_angular_velocity(c);
    d.add_density(p.density());
    d.add_kind(int(p.kind()));
    if (r.has_fluid)
      r.min_density_ratio = r.min_density_ratio > 0 ? std::min(r.min_density_ratio, p.density() / r.fluid.rho0)
                                                    : p.density() / r.fluid.rho0;
  }
  std::vector<std::int64_t> sorted = ids;
  std::sort(sorted.begin(), sorted.end());
  auto dup = std::adjacent_find(sorted.begin(), sorted.end());
  if (dup != sorted.end()) {
    const int at = int(std::find(ids.begin(), ids.end(), *dup) - ids.begin());
    const int again = int(std::find(ids.begin() + at + 1, ids.end(), *dup) - ids.begin());
    wp.child("particle", again)
        .fail("id", "duplicates the id " + std::to_string(*dup) + " of particle[" + std::to_string(at) + "]");
  }
  return list;
}

// Overlap check, near O(N) whatever the spread of sizes. The particles are sorted into levels by
// radius (one level per binary exponent: radii within a factor 2), each level into a hashed grid
// of cells at least its largest diameter across. A particle is compared with those of its own
// level and of every level of larger radii in the 3 x 3 x 3 cells around its own there (its sphere
// grown by that level's largest radius spans no more), so each pair is compared once, from the
// side of the smaller particle, and one large sphere never makes the cells of the small ones
// large. Reported: of the overlapping pairs (i, j), i < j, the one with the smallest i, then the
// smallest j (minimum image on periodic axes). A scene with many overlaps is not searched to the
// end: once one is found, the search stops after a budget of comparisons and reports the
// smallest pair found so far.
void refuse_overlaps(const Where& wp, const ResolvedScene& r) {
  const auto& st = r.dem.particles();
  const int np = st.id_size();
  if (np < 2) return;
  auto pos = [&](int i, int a) { return st.position(3 * i + a); };

  struct Level {
    double max_radius = 0;
    std::array<std::int64_t, 3> cells{};                          // per axis
    std::vector<std::pair<std::uint64_t, int>> members;           // (cell key, particle), sorted
    std::unordered_map<std::uint64_t, std::pair<int, int>> span;  // cell key -> [begin, end) of members
  };
  std::vector<int> exponent(static_cast<std::size_t>(np));
  for (int i = 0; i < np; ++i) exponent[std::size_t(i)] = std::ilogb(st.radius(i));
  std::vector<int> exponents = exponent;
  std::sort(exponents.begin(), exponents.end());
  exponents.erase(std::unique(exponents.begin(), exponents.end()), exponents.end());
  std::vector<int> level_of(static_cast<std::size_t>(np));
  std::vector<Level> levels(exponents.size());
  for (int i = 0; i < np; ++i) {
    const int l =
        int(std::lower_bound(exponents.begin(), exponents.end(), exponent[std::size_t(i)]) - exponents.begin());
    level_of[std::size_t(i)] = l;
    levels[std::size_t(l)].max_radius = std::max(levels[std::size_t(l)].max_radius, st.radius(i));
  }
  // At most 2^20 cells per axis, so that a cell key fits in 60 bits (a larger cell is still correct).
  constexpr double kMaxCellsPerAxis = double(1 << 20);
  for (Level& lv : levels)
    for (int a = 0; a < 3; ++a)
      lv.cells[std::size_t(a)] =
          std::int64_t(std::clamp(std::floor(r.size[std::size_t(a)] / (2 * lv.max_radius)), 1.0, kMaxCellsPerAxis));
  auto cell_of = [&](const Level& lv, int i, int a) {
    const double n = double(lv.cells[std::size_t(a)]);
    return std::int64_t(
        std::clamp(std::floor((pos(i, a) - r.origin[std::size_t(a)]) / r.size[std::size_t(a)] * n), 0.0, n - 1));
  };
  auto key = [](const Level& lv, std::int64_t x, std::int64_t y, std::int64_t z) {
    return std::uint64_t(x + lv.cells[0] * (y + lv.cells[1] * z));
  };
  for (int i = 0; i < np; ++i) {
    Level& lv = levels[std::size_t(level_of[std::size_t(i)])];
    lv.members.emplace_back(key(lv, cell_of(lv, i, 0), cell_of(lv, i, 1), cell_of(lv, i, 2)), i);
  }
  for (Level& lv : levels) {
    std::sort(lv.members.begin(), lv.members.end());
    lv.span.reserve(lv.members.size());
    for (int b = 0, n = int(lv.members.size()); b < n;) {
      int e = b + 1;
      while (e < n && lv.members[std::size_t(e)].first == lv.members[std::size_t(b)].first) ++e;
      lv.span.emplace(lv.members[std::size_t(b)].first, std::pair<int, int>{b, e});
      b = e;
    }
  }

  const std::int64_t budget = 64 * std::int64_t(np) + 1000000;
  std::int64_t compared = 0;
  int best_i = -1, best_j = -1;
  double best_gap = 0;
  for (int p = 0; p < np && !(best_i >= 0 && compared > budget); ++p) {
    const int lp = level_of[std::size_t(p)];
    for (std::size_t l = std::size_t(lp); l < levels.size(); ++l) {
      const Level& lv = levels[l];
      // The distinct cells around p's own along each axis (wrapped on periodic axes).
      std::array<std::array<std::int64_t, 3>, 3> around{};
      std::array<int, 3> count{};
      for (int a = 0; a < 3; ++a) {
        const std::int64_t c = cell_of(lv, p, a), n = lv.cells[std::size_t(a)];
        for (std::int64_t d = -1; d <= 1; ++d) {
          std::int64_t q = c + d;
          if (q < 0 || q >= n) {
            if (!r.particle_periodic[std::size_t(a)]) continue;
            q = (q + n) % n;
          }
          auto& list = around[std::size_t(a)];
          if (std::find(list.begin(), list.begin() + count[std::size_t(a)], q) == list.begin() + count[std::size_t(a)])
            list[std::size_t(count[std::size_t(a)]++)] = q;
        }
      }
      for (int z = 0; z < count[2]; ++z)
        for (int y = 0; y < count[1]; ++y)
          for (int x = 0; x < count[0]; ++x) {
            const auto found =
                lv.span.find(key(lv, around[0][std::size_t(x)], around[1][std::size_t(y)], around[2][std::size_t(z)]));
            if (found == lv.span.end()) continue;
            for (int k = found->second.first; k < found->second.second; ++k) {
              const int q = lv.members[std::size_t(k)].second;
              if (l == std::size_t(lp) && q <= p) continue;  // a pair of one level: once, from its lower index
              ++compared;
              double d2 = 0;
              for (int a = 0; a < 3; ++a) {
                double dd = pos(p, a) - pos(q, a);
                if (r.particle_periodic[std::size_t(a)])
                  dd -= r.size[std::size_t(a)] * std::round(dd / r.size[std::size_t(a)]);
                d2 += dd * dd;
              }
              const double rr = st.radius(p) + st.radius(q);
              if (!(d2 < rr * rr * (1 - 1e-12))) continue;
              const int i = std::min(p, q), j = std::max(p, q);
              if (best_i < 0 || i < best_i || (i == best_i && j < best_j)) {
                best_i = i;
                best_j = j;
                best_gap = std::sqrt(d2) - rr;
              }
            }
          }
    }
  }
  if (best_i >= 0)
    wp.child("particle", best_j)
        .fail("position", "overlaps particle[" + std::to_string(best_i) + "] (gap " + num(best_gap) + " m)");
}

// The speed at which particles are expected to meet, for the contact time of the Hertz and JKR
// laws (whose collisions are shorter the harder they hit): the largest of
//  - the start: the largest relative speed of two particles (no more than the two largest speeds
//    together, nor twice the spread of the velocities), or the fastest one's own against a wall;
//  - the flow, with a fluid: the expected peak flow speed (a particle carried at it meets one at
//    rest), or the starting flow speed where that is larger;
//  - gravity: the speed a particle gains falling with |1 - rho_f/rho_p| g until it meets something
//    gravity does not move (a wall, a fixed or prescribed particle; with a fluid, a particle that
//    settles slower), with a fluid no more than its terminal speed in an unbounded fluid
//    (Abraham's drag, stability.hpp).
struct ImpactSpeed {
  enum class Source { kNone, kStart, kFlow, kGravity };
  double speed = 0;
  Source source = Source::kNone;
  int particle = -1;                             // kStart: the fastest particle; kGravity: the one that settles fastest
  const char* flow_field = "pressure_gradient";  // kFlow: the fluid field that sets the flow
  std::string why;                               // how the speed was found, for the messages
};

ImpactSpeed impact_speed(const sc::Particles& P, const ResolvedScene& r) {
  ImpactSpeed out;
  // The start: two particles meet at no more than the sum of the two largest speeds, nor more than
  // twice the largest distance of a velocity from the centre of the velocities' bounding box (a
  // fixed particle is one at rest); a particle meets a wall at its own speed.
  double first = 0, second = 0;
  int fastest = -1;
  std::array<double, 3> lo{}, hi{};
  bool any = false;
  auto extend = [&](const std::array<double, 3>& v) {
    for (int a = 0; a < 3; ++a) {
      lo[a] = any ? std::min(lo[a], v[a]) : v[a];
      hi[a] = any ? std::max(hi[a], v[a]) : v[a];
    }
    any = true;
  };
  for (int i = 0; i < P.particle_size(); ++i) {
    const auto& p = P.particle(i);
    if (p.kind() == sc::Particle::FIXED) {
      extend({0, 0, 0});
      continue;
    }
    extend(arr(p.velocity()));
    const double v = std::hypot(p.velocity().x(), p.velocity().y(), p.velocity().z());
    if (v > first) {
      second = first;
      first = v;
      fastest = i;
    } else if (v > second) {
      second = v;
    }
  }
  double spread = 0;
  for (int i = 0; i < P.particle_size(); ++i) {
    const auto v =
        P.particle(i).kind() == sc::Particle::FIXED ? std::array<double, 3>{} : arr(P.particle(i).velocity());
    spread = std::max(
        spread, std::hypot(v[0] - 0.5 * (lo[0] + hi[0]), v[1] - 0.5 * (lo[1] + hi[1]), v[2] - 0.5 * (lo[2] + hi[2])));
  }
  const double pair = P.particle_size() > 1 ? std::min(first + second, 2 * spread) : 0.0;
  const double start = std::max(pair, r.dem.walls_size() + r.dem.surfaces_size() > 0 ? first : 0.0);
  if (start > 0) {
    out = {start, ImpactSpeed::Source::kStart, fastest, "", ""};
    out.why =
        "the start's velocities (particle[" + std::to_string(fastest) + "] the fastest, at " + num(first) + " m/s)";
  }
  if (r.has_fluid) {
    const auto& u = r.fluid.initial_velocity;  // lattice units
    const double start = std::sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]) * r.fluid.dx / r.fluid.dt;
    const double flow = std::max(r.fluid.expected_max_velocity, start);
    if (flow > out.speed) {
      out = {flow, ImpactSpeed::Source::kFlow, -1,
             start > r.fluid.expected_max_velocity ? "initial_velocity" : "pressure_gradient", ""};
      out.why = start > r.fluid.expected_max_velocity ? "the fluid's starting velocity"
                                                      : "the expected peak flow speed (" + r.fluid.flow_estimate + ")";
    }
  }
  const double g = std::hypot(r.gravity[0], r.gravity[1], r.gravity[2]);
  if (g > 0) {
    // How far a particle can fall before it meets something at rest: across the box to a wall
    // along g; where g points along periodic axes only, to an extra wall across g, no more than
    // the longest way across the box; to a fixed or prescribed particle, for the whole run. Where
    // there is none of these, all fall together in a vacuum, and gravity adds no speed between them.
    double across = std::numeric_limits<double>::infinity(), longest = 0;
    for (int a = 0; a < 3; ++a) {
      if (r.gravity[a] == 0) continue;
      const double d = r.size[a] * g / std::abs(r.gravity[a]);
      longest = std::max(longest, d);
      if (!r.particle_periodic[a]) across = std::min(across, d);
    }
    for (const auto& w : r.dem.walls())
      if (!std::isfinite(across) &&
          w.normal(0) * r.gravity[0] + w.normal(1) * r.gravity[1] + w.normal(2) * r.gravity[2] != 0)
        across = longest;
    if (!std::isfinite(across) && r.dem.surfaces_size() > 0) across = longest;  // a surface may lie across g
    bool at_rest = false;                                                       // a particle gravity does not move
    for (const auto& p : P.particle()) at_rest = at_rest || p.kind() != sc::Particle::FREE;
    const double rho_f = r.has_fluid ? r.fluid.rho0 : 0.0;
    const double run = double(r.steps) * r.dt;
    for (int i = 0; i < P.particle_size(); ++i) {
      const auto& p = P.particle(i);
      if (p.kind() != sc::Particle::FREE) continue;
      const double g_eff = std::abs(1 - rho_f / p.density()) * g;
      // In a fluid, particles of unlike sizes settle at unlike speeds: up to the terminal one.
      double v = std::isfinite(across) ? std::sqrt(2 * g_eff * across) : at_rest || r.has_fluid ? g_eff * run : 0.0;
      if (r.has_fluid)
        v = std::min(v, stability::abraham_terminal_speed(2 * p.radius(), p.density() / rho_f, r.fluid.nu, g));
      if (v > out.speed) {
        out = {v, ImpactSpeed::Source::kGravity, i, "", ""};
        out.why = std::string(r.has_fluid ? "settling" : "falling") + " under gravity (particle[" + std::to_string(i) +
                  "]" +
                  (std::isfinite(across) ? " across the box"
                   : r.has_fluid         ? ""
                                         : " for the whole run") +
                  ")";
      }
    }
  }
  return out;
}

// The shortest collision the particles can have (dem::ContactLaw::contact_time): each free
// particle (all of them when none is free) against one like it, m* = m/2 and R* = R/2, when there
// are two or more, and against a wall, m* = m and R* = R, when there are walls, at the impact
// speed. A pair of unlike particles lasts longer than the shorter of the two like pairs in every
// case of practice (the contact time grows with m* and, for Hertz, falls only as R*^(-1/5)).
struct LimitingContact {
  dem::ContactTime time;
  int particle = -1;
  bool wall = false;
};

LimitingContact limiting_contact(const sc::Particles& P, const ParticleList& list, const dem::ContactLaw& law,
                                 double wall_surface_energy, const ImpactSpeed& impact, const ResolvedScene& r) {
  const bool pairs = P.particle_size() > 1, walls = r.dem.walls_size() + r.dem.surfaces_size() > 0;
  bool any_free = false;
  for (const auto& p : P.particle()) any_free = any_free || p.kind() == sc::Particle::FREE;
  LimitingContact out;
  out.time.seconds = std::numeric_limits<double>::infinity();
  auto consider = [&](int i, bool wall) {
    const double m = list.mass[std::size_t(i)], radius = P.particle(i).radius();
    const dem::ContactCase c = wall ? dem::ContactCase{m, radius, wall_surface_energy, impact.speed}
                                    : dem::ContactCase{m / 2, radius / 2, r.dem.surface_energy(), impact.speed};
    const dem::ContactTime t = law.contact_time(c);
    if (out.particle < 0 || t.seconds < out.time.seconds) out = {t, i, wall};
  };
  for (int i = 0; i < P.particle_size(); ++i) {
    if (any_free && P.particle(i).kind() != sc::Particle::FREE) continue;
    if (pairs) consider(i, false);
    if (walls || !pairs) consider(i, true);  // a lone particle in a periodic box: as against a wall
  }
  return out;
}

// How the contact time was found, for `check` and the messages.
std::string describe(const LimitingContact& c, const ImpactSpeed& impact, const ParticleList& list) {
  const std::string who = c.wall ? "particle[" + std::to_string(c.particle) + "] against a wall"
                                 : "two particles like particle[" + std::to_string(c.particle) + "]";
  const std::string mass = " (mass " + num(list.mass[std::size_t(c.particle)]) + " kg)";
  switch (c.time.basis) {
    case dem::ContactTimeBasis::kSpring:
      return "pi sqrt(m*/k_N) of " + who + mass;
    case dem::ContactTimeBasis::kDamping:
      return "pi m*/eta_N of " + who + mass +
             ": the dashpot of the restitution stops the contact sooner than its spring";
    case dem::ContactTimeBasis::kImpact:
      return "a Hertz collision 2.87 (m*^2 / (R* E*^2 v))^(1/5) of " + who + mass + " at v = " + num(impact.speed) +
             " m/s from " + impact.why + ", largest overlap " + num(c.time.peak_overlap) + " m";
    case dem::ContactTimeBasis::kNoSpeed:
      return "pi sqrt(m*/k) of " + who + mass +
             " at the stiffness of an overlap of 1 % of R* (no impact speed in the scene)";
    case dem::ContactTimeBasis::kAdhesion:
      return "pi sqrt(m*/k0) of " + who + mass + " held by adhesion: k0 = (4/3) E* a0 = " + num(c.time.stiffness) +
             " N/m at the zero-load radius a0 = " + num(c.time.zero_load_radius) + " m";
  }
  return "";
}

double median(std::vector<double> v) {
  std::nth_element(v.begin(), v.begin() + std::ptrdiff_t(v.size() / 2), v.end());
  return v[v.size() / 2];
}

// The DEM step against the contact time of the shortest collision (limiting_contact): refused
// above a fifth of it, a warning above a twentieth. The refusal names what sets the short time, the
// first that applies: the limiting particle's density where it is outside the densities of solids
// (1 to 1e5 kg/m^3) or far below the others' (under 1e-3 of the median), or its radius where that
// is under 1e-3 of the median; the surface energy where adhesion sets the stiffness; the source of
// the impact speed where the collision would overlap by more than 1 % of R* (a harder impact than
// the stiffness alone gives); the restitution where the linear dashpot sets it; else the stiffness.
void check_dem_step(const Where& root, const Where& wp, const sc::Particles& P, const ParticleList& list,
                    ResolvedScene& r) {
  const std::string& model = r.dem.contact_model();
  const dem::ContactLaw law(model, dem_service::contact_params(r.dem));
  // The surface energy of the stickiest wall (the DEM's rule: a wall's own, else the particles').
  double wall_gamma = 0;
  for (const auto& w : r.dem.walls())
    if (!w.non_adhesive())
      wall_gamma = std::max(wall_gamma, w.has_surface_energy() ? w.surface_energy() : r.dem.surface_energy());
  for (const auto& s : r.dem.surfaces())
    if (!s.non_adhesive())
      wall_gamma = std::max(wall_gamma, s.has_surface_energy() ? s.surface_energy() : r.dem.surface_energy());
  bool own_gamma = P.has_wall_surface_energy();
  for (const auto& s : r.dem.surfaces()) own_gamma = own_gamma || s.has_surface_energy();
  const bool wall_gamma_given = own_gamma && wall_gamma != r.dem.surface_energy();
  // Every contact of a particle is bounded by the particle against a wall (dem::ContactLaw).
  for (int i = 0; i < P.particle_size(); ++i)
    for (const bool wall : {false, true}) {
      if (wall && !wall_gamma_given) continue;
      const dem::ContactCase c{list.mass[std::size_t(i)], P.particle(i).radius(),
                               wall ? wall_gamma : r.dem.surface_energy(), 0};
      if (const auto problem = law.range_problem(c)) {
        const std::string field = wall && problem->field == "surface_energy" ? "wall_surface_energy" : problem->field;
        wp.fail(field.c_str(),
                problem->what + " (particle[" + std::to_string(i) + "] against a wall bounds its contacts)");
      }
    }
  // A positive normal number: the time and fluid sections see to it.
  const double sub = r.dt / r.dem_substeps;
  const ImpactSpeed impact = impact_speed(P, r);
  const LimitingContact c = limiting_contact(P, list, law, wall_gamma, impact, r);
  r.dem_contact_time = c.time.seconds;
  r.dem_contact_estimate = describe(c, impact, list);
  if (!std::isfinite(r.dem_contact_time))  // a spring so soft against a mass so large: no contact at all
    wp.fail(stiffness_parameter(model).c_str(), "gives a contact time of " + num(r.dem_contact_time) + " s (" +
                                                    r.dem_contact_estimate + "): not a finite number");
  if (sub > dem::largest_stable_substep(r.dem_contact_time)) {
    const std::string what = "the DEM step dt/" + std::to_string(r.dem_substeps) + " = " + num(sub) +
                             " s exceeds a fifth of the contact time " + num(r.dem_contact_time) + " s (" +
                             r.dem_contact_estimate + ")";
    const Where wi = wp.child("particle", c.particle);
    const auto& p = P.particle(c.particle);
    std::vector<double> densities, radii;
    for (const auto& q : P.particle()) densities.push_back(q.density()), radii.push_back(q.radius());
    const double median_density = median(densities), median_radius = median(radii);
    if (p.density() < 1 || p.density() > 1e5 || p.density() < 1e-3 * median_density)
      wi.fail("density", what + "; its density of " + num(p.density()) + " kg/m^3 sets it (" +
                             (p.density() < 1e-3 * median_density ? "the median is " + num(median_density) + " kg/m^3"
                                                                  : "solids lie between 1 and 1e5 kg/m^3") +
                             "): check it, or raise time.dem_substeps");
    if (p.radius() < 1e-3 * median_radius)
      wi.fail("radius", what + "; its radius of " + num(p.radius()) + " m, against a median of " + num(median_radius) +
                            " m, sets it: check it, or raise time.dem_substeps");
    if (c.time.basis == dem::ContactTimeBasis::kAdhesion) {
      const char* field = c.wall && wall_gamma_given ? "wall_surface_energy" : "surface_energy";
      wp.fail(field, what +
                         "; the adhesion sets that stiffness (a0 grows as the cube root of the surface energy): "
                         "lower " +
                         std::string(field) + ", or raise time.dem_substeps");
    }
    const double r_star = c.wall ? p.radius() : p.radius() / 2;
    if (c.time.basis == dem::ContactTimeBasis::kImpact && c.time.peak_overlap > 0.01 * r_star) {
      const std::string fix = "; so fast an impact (an overlap of " + num(c.time.peak_overlap / r_star) +
                              " R*) sets it: lower the speed, or raise time.dem_substeps";
      switch (impact.source) {
        case ImpactSpeed::Source::kStart:
          wp.child("particle", impact.particle).fail("velocity", what + fix);
        case ImpactSpeed::Source::kFlow:
          root.child("fluid").fail(impact.flow_field, what + fix);
        case ImpactSpeed::Source::kGravity:
          root.fail("gravity", what + fix);
        case ImpactSpeed::Source::kNone:
          break;
      }
    }
    if (c.time.basis == dem::ContactTimeBasis::kDamping)
      wp.fail("restitution", what + "; raise the restitution, or raise time.dem_substeps");
    wp.fail(stiffness_parameter(model).c_str(), what + "; lower the stiffness, or raise time.dem_substeps");
  }
  if (sub > dem::largest_accurate_substep(r.dem_contact_time))
    r.warnings.push_back("DEM step is " + num(sub / r.dem_contact_time) + " of the contact time " +
                         num(r.dem_contact_time) + " s (" + r.dem_contact_estimate +
                         "): contacts resolved by fewer than 20 steps are not accurate; raise time.dem_substeps");
}

}  // namespace

void resolve_particles(const Where& root, ResolvedScene& r) {
  const sc::Scene& s = r.scene;
  const int np = s.has_particles() ? s.particles().particle_size() + s.particles().fill_size() : 0;
  r.has_particles = np > 0;
  if (s.has_particles() && np == 0 && s.particles().wall_size() > 0)
    r.warnings.push_back("particles.wall given but no particles: walls ignored");
  if (!r.has_particles) return;
  const Where wp = root.child("particles");
  const sc::Particles& P = s.particles();
  resolve_contact(wp, P, r.dem);
  const std::vector<Plane> planes = resolve_walls(root, wp, P, r);
  resolve_fills(wp, planes, r);
  const ParticleList list = resolve_particle_list(root, wp, P, planes, r);
  refuse_overlaps(wp, r);
  check_dem_step(root, wp, P, list, r);
}

}  // namespace coord
