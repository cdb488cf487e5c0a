// DemSystem: validation, the derived per-particle data and the sub-step loop (velocity Verlet).
// The contacts and their history are kept by ContactBook (contact_book.hpp); the contact law
// itself lives in one file per model, listed in one table (contact_models.hpp).
#include "dem/dem.hpp"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <sstream>
#include <stdexcept>
#include <unordered_map>
#include <unordered_set>
#include <variant>

#include "contact_book.hpp"
#include "contact_models.hpp"

namespace dem {
namespace {

constexpr const char* kAxisName[3] = {"x", "y", "z"};

bool finite(const Vec3& v) { return v.allFinite(); }
bool finite(double v) { return std::isfinite(v); }

template <class... Parts>
[[noreturn]] void fail(const Parts&... parts) {
  std::ostringstream out;
  out.precision(6);
  (out << ... << parts);
  throw std::invalid_argument(out.str());
}

// Shared by mass and buoyancy so that rho_f = rho_p cancels exactly: (rho V) / (rho V) = 1.
double sphere_volume(double r) { return (4.0 / 3.0) * std::numbers::pi * r * r * r; }

std::string str(const Vec3& v) {
  std::ostringstream out;
  out.precision(6);
  out << "(" << v.x() << ", " << v.y() << ", " << v.z() << ")";
  return out.str();
}

// The surface energy of a wall or surface `where`: its own, else the particles' (0 when it is not
// adhesive); throws for one out of range or one that a non-adhesive model cannot honour.
double wall_gamma(const DemSetup& setup, const std::string& where, bool adhesive_wall, std::optional<double> own) {
  const bool adhesive = contact_model_is_adhesive(setup.contact_model);
  if (own) {
    const double gamma = *own;
    const ContactParamInfo& declared = contact_parameter("wall_surface_energy");
    if (!declared.range.contains(gamma)) {
      fail(where, ": surface_energy must be ", declared.range.text(declared.unit), " (got ", gamma, ")");
    }
    if (!adhesive && gamma != 0) {
      fail(where, ": surface_energy > 0 needs an adhesive contact model; '", setup.contact_model,
           "' is not adhesive (got ", gamma, ")");
    }
  }
  return adhesive_wall ? own.value_or(setup.contact.surface_energy) : 0.0;
}

}  // namespace

std::optional<DerivedProblem> particle_problem(const DemSetup& setup, const ParticleInit& p) {
  const double r = p.radius, rho = p.density;
  auto text = [](const auto&... parts) {
    std::ostringstream out;
    out.precision(6);
    (out << ... << parts);
    return out.str();
  };
  const double volume = sphere_volume(r);
  if (!is_normal_positive(volume))
    return DerivedProblem{"radius", text("of ", r, " m gives a volume (4/3) pi r^3 of ", volume,
                                         " m^3, out of the range of double precision (about 1e-308 to 1e308)")};
  // As add_particle and refresh_derived compute them.
  const double mass = rho * volume;
  const double inertia = 0.4 * mass * r * r;
  if (!is_normal_positive(mass))
    return DerivedProblem{"density", text("of ", rho, " kg/m^3 gives the particle of radius ", r, " m a mass of ", mass,
                                          " kg, out of the range of double precision (about 1e-308 to 1e308)")};
  if (!is_normal_positive(inertia)) {
    const bool radius_alone = !is_normal_positive(0.4 * volume * r * r);  // inertia / density
    return DerivedProblem{radius_alone ? "radius" : "density",
                          text("gives a moment of inertia (2/5) m r^2 of ", inertia, " kg m^2 (radius ", r, " m, mass ",
                               mass, " kg), out of the range of double precision")};
  }
  const double buoyancy = 1.0 - (setup.fluid_density * volume) / mass;
  if (!std::isfinite(buoyancy))
    return DerivedProblem{"density", text("of ", rho, " kg/m^3 in a fluid of ", setup.fluid_density,
                                          " kg/m^3 gives a buoyancy factor 1 - rho_f / rho_p of ", buoyancy)};
  const Vec3 acceleration = buoyancy * setup.gravity;
  const double weight = mass * setup.gravity.norm();
  const double potential = (mass - setup.fluid_density * volume) * setup.gravity.dot(p.position);
  if (!finite(acceleration) || !std::isfinite(weight) || !std::isfinite(potential))
    return DerivedProblem{
        "gravity", text("of ", str(setup.gravity), " m/s^2 gives the particle of mass ", mass, " kg a weight of ",
                        weight, " N, an acceleration of ", str(acceleration),
                        " m/s^2 (with buoyancy) and a potential energy of ", potential, " J: not all finite numbers")};
  if (p.motion == Motion::kFixed) return std::nullopt;  // held at rest: its velocities are dropped
  // As kinetic_energy() sums them.
  const double translation = mass * p.velocity.squaredNorm(), rotation = inertia * p.angular_velocity.squaredNorm();
  if (!std::isfinite(translation))
    return DerivedProblem{"velocity",
                          text("of ", str(p.velocity), " m/s gives the particle of mass ", mass,
                               " kg a kinetic energy m v^2 / 2 of ", 0.5 * translation, " J: not a finite number")};
  if (!std::isfinite(rotation) || !std::isfinite(translation + rotation))
    return DerivedProblem{
        "angular_velocity",
        text("of ", str(p.angular_velocity), " rad/s gives the particle of moment of inertia ", inertia,
             " kg m^2 a kinetic energy of rotation I w^2 / 2 of ", 0.5 * rotation, " J: not a finite number")};
  return std::nullopt;
}

struct DemSystem::Impl {
  ContactModel model;                       // one alternative per model file (contact_models.hpp)
  std::optional<ContactLaw> law;            // the same model, for the range checks of add_particle
  double pair_surface_energy = 0;           // gamma of particle-particle contacts [J/m^2]
  std::vector<double> wall_surface_energy;  // gamma per wall (0: non-adhesive) [J/m^2]
  std::vector<double> surface_energy;       // gamma per triangulated surface [J/m^2]
  PeriodicBox box;
  std::vector<PlaneWall> walls;

  // Derived per-particle data, refreshed by DemSystem::prepare().
  std::vector<double> inv_mass, inv_inertia;  // 0 for fixed particles
  std::vector<double> buoyancy_factor;        // 1 - rho_f / rho_p: (m - rho_f V) g = m g factor
  double max_radius = 0;
  std::unordered_set<std::int64_t> ids;
  // Predicted full-step velocities v(n) + dt a(n) for the normal dashpot (DemSystem::advance).
  std::vector<Vec3> predicted_velocity;

  ContactBook book;  // the Verlet list, wall slots and contact history

  ContactScene scene() const {
    return {model, box, walls, pair_surface_energy, wall_surface_energy, surface_energy, inv_mass, predicted_velocity};
  }
};

// ---------------------------------------------------------------------------------------------
// Construction and validation

DemSystem::DemSystem(const DemSetup& setup) : setup_(setup), impl_(std::make_unique<Impl>()) {
  if (!is_normal_positive(setup.substep)) {
    fail("substep must be > 0 s and a normal number, at least 2.2e-308 s (got ", setup.substep, ")");
  }
  for (int a = 0; a < 3; ++a) {
    if (!finite(setup.domain_lo[a]) || !finite(setup.domain_hi[a]) || !(setup.domain_hi[a] > setup.domain_lo[a])) {
      fail("domain_hi.", kAxisName[a], " must be > domain_lo.", kAxisName[a], " (got lo ", setup.domain_lo[a], ", hi ",
           setup.domain_hi[a], ")");
    }
  }
  if (!finite(setup.gravity)) fail("gravity must be finite (got ", str(setup.gravity), ")");
  if (!(setup.fluid_density >= 0) || !finite(setup.fluid_density)) {
    fail("fluid_density must be >= 0 kg/m^3 (got ", setup.fluid_density, ")");
  }
  // The model validates its own parameters (naming them) and holds plain numbers after.
  impl_->model = make_contact_model(setup.contact_model, setup.contact);
  const bool adhesive = contact_model_is_adhesive(setup.contact_model);
  const ContactParams& c = setup.contact;
  if (!adhesive && c.surface_energy != 0) {
    fail("contact.surface_energy > 0 needs an adhesive contact model; '", setup.contact_model,
         "' is not adhesive (got ", c.surface_energy, ")");
  }
  for (std::size_t w = 0; w < setup.walls.size(); ++w) {
    const PlaneWall& wall = setup.walls[w];
    const double len = wall.normal.norm();
    if (!finite(wall.point) || !finite(wall.normal) || !(len > 0)) {
      fail("walls[", w, "]: normal must be a finite non-zero vector and point finite (got normal ", str(wall.normal),
           ", point ", str(wall.point), ")");
    }
    setup_.walls[w].normal = wall.normal / len;
    impl_->wall_surface_energy.push_back(
        wall_gamma(setup, "walls[" + std::to_string(w) + "]", wall.adhesive, wall.surface_energy));
  }
  for (std::size_t k = 0; k < setup.surfaces.size(); ++k) {
    const geom::Surface& surface = setup.surfaces[k];
    const std::string where = "surfaces[" + std::to_string(k) + "] ('" + surface.name + "')";
    if (surface.triangles.empty()) fail(where, ": has no triangles");
    if (const auto problem = geom::surface_problem(surface)) fail(where, ": ", *problem);
    impl_->surface_energy.push_back(wall_gamma(setup, where, surface.adhesive, surface.surface_energy));
  }
  impl_->pair_surface_energy = c.surface_energy;
  impl_->law = ContactLaw(setup.contact_model, c);

  impl_->box.periodic = setup.periodic;
  impl_->box.period = setup.domain_hi - setup.domain_lo;
  impl_->box.half_period = 0.5 * impl_->box.period;
  impl_->walls = setup_.walls;
}

DemSystem::~DemSystem() = default;
DemSystem::DemSystem(DemSystem&&) noexcept = default;
DemSystem& DemSystem::operator=(DemSystem&&) noexcept = default;

DemSystem::DemSystem(const DemSystem& other)
    : setup_(other.setup_),
      particles_(other.particles_),
      substep_count_(other.substep_count_),
      forces_valid_(other.forces_valid_),
      impl_(std::make_unique<Impl>(*other.impl_)) {}

DemSystem& DemSystem::operator=(const DemSystem& other) {
  if (this != &other) *this = DemSystem(other);
  return *this;
}

void DemSystem::add_particle(const ParticleInit& p) {
  const std::int64_t id = p.id;
  if (!(p.radius > 0) || !finite(p.radius)) {
    fail("particle ", id, ": radius must be > 0 m (got ", p.radius, ")");
  }
  if (!(p.density > 0) || !finite(p.density)) {
    fail("particle ", id, ": density must be > 0 kg/m^3 (got ", p.density, ")");
  }
  for (int a = 0; a < 3; ++a) {
    if (!(p.position[a] >= setup_.domain_lo[a] && p.position[a] <= setup_.domain_hi[a])) {
      fail("particle ", id, ": position.", kAxisName[a], " must be in [", setup_.domain_lo[a], ", ",
           setup_.domain_hi[a], "] m (got ", p.position[a], ")");
    }
    // A pair may touch through one periodic image only: L >= 2 (r_i + r_j) for all pairs.
    const double length = setup_.domain_hi[a] - setup_.domain_lo[a];
    if (setup_.periodic[a] && 4.0 * p.radius > length) {
      fail("particle ", id, ": radius must be <= 1/4 of the periodic domain length along ", kAxisName[a], " (",
           0.25 * length, " m) for the minimum image (got ", p.radius, ")");
    }
  }
  if (!finite(p.velocity) || !finite(p.angular_velocity)) {
    fail("particle ", id, ": velocity and angular_velocity must be finite");
  }
  if (p.motion != Motion::kFree && p.motion != Motion::kFixed && p.motion != Motion::kPrescribed) {
    fail("particle ", id, ": motion must be kFree, kFixed or kPrescribed");
  }
  if (const auto problem = particle_problem(setup_, p)) fail("particle ", id, ": ", problem->field, " ", problem->what);
  // The particle against a wall of each surface energy: m* = m, R* = R bound every contact it has
  // (the model's forces, energies and damping grow with both).
  {
    const double mass = p.density * sphere_volume(p.radius);
    double gamma = impl_->pair_surface_energy;
    for (const double w : impl_->wall_surface_energy) gamma = std::max(gamma, w);
    for (const double w : impl_->surface_energy) gamma = std::max(gamma, w);
    if (const auto problem = impl_->law->range_problem({mass, p.radius, gamma, 0.0}))
      fail("particle ", id, ": contact.", problem->field, " ", problem->what);
  }
  if (!impl_->ids.insert(id).second) fail("particle ", id, ": id is already in use");

  const double mass = p.density * sphere_volume(p.radius);
  const bool fixed = p.motion == Motion::kFixed;
  Particles& s = particles_;
  s.id.push_back(id);
  s.radius.push_back(p.radius);
  s.mass.push_back(mass);
  s.inertia.push_back(0.4 * mass * p.radius * p.radius);
  s.position.push_back(p.position);
  s.velocity.push_back(fixed ? Vec3::Zero() : p.velocity);
  s.angular_velocity.push_back(fixed ? Vec3::Zero() : p.angular_velocity);
  s.external_force.push_back(Vec3::Zero());
  s.external_torque.push_back(Vec3::Zero());
  s.contact_force.push_back(Vec3::Zero());
  s.contact_torque.push_back(Vec3::Zero());
  s.motion.push_back(p.motion);
  forces_valid_ = false;
}

void DemSystem::set_external_loads(const std::vector<Vec3>& force, const std::vector<Vec3>& torque) {
  const std::size_t n = particles_.size();
  if (force.size() != n || torque.size() != n) {
    fail("external loads: force and torque must have one entry per particle (", n, "), got ", force.size(), " and ",
         torque.size());
  }
  for (std::size_t i = 0; i < n; ++i) {
    if (!finite(force[i]) || !finite(torque[i])) {
      fail("external loads: particle ", particles_.id[i], ": force and torque must be finite");
    }
  }
  particles_.external_force = force;
  particles_.external_torque = torque;
}

double DemSystem::contact_time_scale(double min_mass, double normal_stiffness) {
  if (!(min_mass > 0) || !(normal_stiffness > 0)) {
    fail("contact_time_scale: min_mass must be > 0 kg and normal_stiffness > 0 N/m (got ", min_mass, ", ",
         normal_stiffness, ")");
  }
  return std::sqrt(min_mass / normal_stiffness);
}

std::vector<ContactModelInfo> DemSystem::available_contact_models() { return contact_model_table(); }

// ---------------------------------------------------------------------------------------------
// Time integration

// Refreshes what advance() derives from the particle arrays (which the caller may have changed
// through mutable_particles()), re-keys the contact history by id and evaluates the forces of the
// current state without accumulating tangential displacement.
void DemSystem::prepare() {
  refresh_derived();
  // Cached per-contact constants (JKR a0) are recomputed: the radii may have changed.
  impl_->book.forget_cached_constants();
  compute_forces(0.0);
  forces_valid_ = true;
}

void DemSystem::refresh_derived() {
  Impl& m = *impl_;
  Particles& p = particles_;
  const std::size_t n = p.size();
  m.inv_mass.resize(n);
  m.inv_inertia.resize(n);
  m.buoyancy_factor.resize(n);
  m.max_radius = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const bool fixed = p.motion[i] == Motion::kFixed;
    const bool driven = fixed || p.motion[i] == Motion::kPrescribed;  // no force changes its motion
    const double r = p.radius[i];
    const double volume = sphere_volume(r);
    m.inv_mass[i] = driven ? 0.0 : 1.0 / p.mass[i];
    m.inv_inertia[i] = driven ? 0.0 : 1.0 / p.inertia[i];
    m.buoyancy_factor[i] = 1.0 - (setup_.fluid_density * volume) / p.mass[i];
    if (fixed) {
      p.velocity[i].setZero();
      p.angular_velocity[i].setZero();
    }
    m.max_radius = std::max(m.max_radius, r);
    for (int a = 0; a < 3; ++a) {  // wrap periodic coordinates into [lo, hi)
      if (!setup_.periodic[a]) continue;
      const double lo = setup_.domain_lo[a], len = m.box.period[a];
      double& x = p.position[i][a];
      x -= len * std::floor((x - lo) / len);
      if (x >= setup_.domain_hi[a]) x = lo;
    }
  }
  m.predicted_velocity = p.velocity;
  // break_separation grows with R* and gamma: R* = max_radius bounds it for every pair.
  auto break_separation = [&](double gamma) {
    return std::visit([&](const auto& model) { return model.break_separation(m.max_radius, gamma); }, m.model);
  };
  const double hold_margin = break_separation(m.pair_surface_energy);
  double wall_hold_margin = 0;
  for (const double gamma : m.wall_surface_energy)
    wall_hold_margin = std::max(wall_hold_margin, break_separation(gamma));
  for (const double gamma : m.surface_energy) wall_hold_margin = std::max(wall_hold_margin, break_separation(gamma));
  m.book.configure(setup_, m.walls, m.max_radius, hold_margin, wall_hold_margin, n);
  if (m.book.sync(p, m.walls.size())) {
    m.ids.clear();
    for (std::size_t i = 0; i < n; ++i) m.ids.insert(p.id[i]);
  }
}

DemState DemSystem::state() const {
  const Impl& m = *impl_;
  DemState out;
  out.particles = particles_;
  out.substep_count = substep_count_;
  m.book.export_to(out, m.walls.size());
  return out;
}

void DemSystem::restore(const DemState& s) {
  const Particles& p = s.particles;
  const std::size_t n = p.size();
  auto same = [n](const auto& v) { return v.size() == n; };
  if (!(same(p.radius) && same(p.mass) && same(p.inertia) && same(p.position) && same(p.velocity) &&
        same(p.angular_velocity) && same(p.external_force) && same(p.external_torque) && same(p.contact_force) &&
        same(p.contact_torque) && same(p.motion))) {
    fail("restore: the particle arrays of the state differ in length");
  }
  std::unordered_map<std::int64_t, std::uint32_t> index;
  index.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    if (!index.emplace(p.id[i], static_cast<std::uint32_t>(i)).second)
      fail("restore: particle id ", p.id[i], " appears twice");
  }
  auto lookup = [&](std::int64_t id) {
    const auto it = index.find(id);
    if (it == index.end()) fail("restore: contact refers to unknown particle id ", id);
    return it->second;
  };
  const std::size_t nw = setup_.walls.size();
  for (const DemState::Wall& w : s.walls) {
    lookup(w.particle);
    if (w.wall >= nw) fail("restore: wall contact of particle ", w.particle, " names wall ", w.wall, " of ", nw);
  }
  std::vector<std::uint32_t> surface_particle;
  std::vector<std::uint8_t> per_particle(n, 0);
  for (const DemState::SurfaceContact& c : s.surface_contacts) {
    const std::uint32_t i = lookup(c.particle);
    if (c.surface >= setup_.surfaces.size())
      fail("restore: surface contact of particle ", c.particle, " names surface ", c.surface, " of ",
           setup_.surfaces.size());
    if (!finite(c.normal) || !(std::abs(c.normal.norm() - 1) < 1e-6))
      fail("restore: surface contact of particle ", c.particle, " has a normal that is not a unit vector");
    if (++per_particle[i] > SurfaceContacts::kMaxPerParticle)
      fail("restore: particle ", c.particle, " has more than ", SurfaceContacts::kMaxPerParticle, " surface contacts");
    surface_particle.push_back(i);
  }
  std::vector<ContactBook::PairEntry> pairs;
  pairs.reserve(s.pairs.size());
  for (const DemState::Pair& e : s.pairs) {
    ContactBook::PairEntry entry{lookup(e.owner), lookup(e.partner), from_spring_state(e.spring)};
    if (entry.owner > entry.partner) {
      std::swap(entry.owner, entry.partner);
      entry.history = entry.history.seen_from_partner();
    }
    pairs.push_back(entry);
  }
  std::vector<ContactBook::WallEntry> walls;
  walls.reserve(s.walls.size());
  for (const DemState::Wall& w : s.walls) walls.push_back({index[w.particle], w.wall, from_spring_state(w.spring)});
  // Validated: replace the state.
  Impl& m = *impl_;
  particles_ = p;
  substep_count_ = s.substep_count;
  m.ids.clear();
  for (std::size_t i = 0; i < n; ++i) m.ids.insert(p.id[i]);
  m.book.restore(std::move(pairs), walls, s.surface_contacts, surface_particle, p, nw);
  refresh_derived();  // ids already match: the history just built is kept as it is
  forces_valid_ = true;
}

// Velocity Verlet (kick-drift-kick) per sub-step of dt:
//   v(n+1/2) = v(n) + dt/2 a(n);  x(n+1) = x(n) + dt v(n+1/2);  a(n+1) = F(x(n+1), ...) / m;
//   v(n+1) = v(n+1/2) + dt/2 a(n+1).
// The same kicks integrate the spin with torque / I (spheres need no orientation).
// Velocity-dependent forces, which an explicit scheme cannot evaluate at v(n+1):
//  - tangential: the displacement increment v_t dt and the tangential dashpot use the half-step
//    velocities v(n+1/2), omega(n+1/2) (midpoint rule for xi, like the drift). The tangential
//    dashpot is stiff (the spin adds 5/2 to the inverse mass of each sphere at the contact
//    point), and the half-step form has twice the stability limit of a predicted velocity.
//  - normal dashpot: the predicted full-step velocity v(n) + dt a(n), second order. With the
//    half-step velocity the restitution at dt = t_c/50 is off by -2.7 % for e = 0.2 (first
//    order, the damping lags by dt/2); with the prediction by -0.4 %.
void DemSystem::advance(std::int64_t substeps) {
  if (substeps < 0) fail("substeps must be >= 0 (got ", substeps, ")");
  if (!forces_valid_) prepare();
  Impl& m = *impl_;
  Particles& p = particles_;
  const std::size_t n = p.size();
  const double dt = setup_.substep, half = 0.5 * dt;
  const Vec3 g = setup_.gravity;

  // First kick and drift in one pass over the particles (one sweep of the arrays instead of
  // two: at 100k particles a sub-step is bound by memory traffic), which also measures the
  // largest displacement since the Verlet list was built.
  const double skin = m.book.skin(), limit2 = 0.25 * skin * skin;
  const std::vector<Vec3>& build_position = m.book.build_position();
  auto first_kick_and_drift = [&]() {
    const bool list_valid = m.book.list_valid();
    double moved2 = 0;
    for (std::size_t i = 0; i < n; ++i) {
      if (m.inv_mass[i] != 0) {  // free
        const Vec3 dv = half * ((p.contact_force[i] + p.external_force[i]) * m.inv_mass[i] + m.buoyancy_factor[i] * g);
        p.velocity[i] += dv;
        m.predicted_velocity[i] = p.velocity[i] + dv;
        p.angular_velocity[i] += half * m.inv_inertia[i] * (p.contact_torque[i] + p.external_torque[i]);
      }
      if (p.motion[i] == Motion::kFixed) continue;  // free and prescribed particles move
      Vec3& x = p.position[i];
      x += dt * p.velocity[i];
      for (int a = 0; a < 3; ++a) {
        if (!setup_.periodic[a]) continue;
        const double lo = setup_.domain_lo[a], hi = setup_.domain_hi[a];
        if (x[a] >= hi) {
          x[a] -= m.box.period[a];
        } else if (x[a] < lo) {
          x[a] += m.box.period[a];
        }
        if (!(x[a] >= lo && x[a] < hi)) {  // moved more than a period, or rounded onto hi
          x[a] -= m.box.period[a] * std::floor((x[a] - lo) / m.box.period[a]);
          if (!(x[a] < hi)) x[a] = lo;
        }
      }
      if (list_valid) moved2 = std::max(moved2, m.box.minimum_image(x - build_position[i]).squaredNorm());
    }
    if (moved2 > limit2) m.book.invalidate();  // some pair may have come within reach
  };
  auto kick = [&]() {
    for (std::size_t i = 0; i < n; ++i) {
      if (m.inv_mass[i] == 0) continue;  // fixed
      p.velocity[i] += half * ((p.contact_force[i] + p.external_force[i]) * m.inv_mass[i] + m.buoyancy_factor[i] * g);
      p.angular_velocity[i] += half * m.inv_inertia[i] * (p.contact_torque[i] + p.external_torque[i]);
    }
  };
  for (std::int64_t s = 0; s < substeps; ++s) {
    first_kick_and_drift();
    compute_forces(dt);
    kick();
    ++substep_count_;
  }
}

void DemSystem::compute_forces(double history_dt) { impl_->book.evaluate(impl_->scene(), particles_, history_dt); }

// ---------------------------------------------------------------------------------------------
// Diagnostics

double DemSystem::kinetic_energy() const {
  const Particles& p = particles_;
  double e = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    e += 0.5 * (p.mass[i] * p.velocity[i].squaredNorm() + p.inertia[i] * p.angular_velocity[i].squaredNorm());
  }
  return e;
}

double DemSystem::potential_energy() const {
  const Particles& p = particles_;
  const double rho_f = setup_.fluid_density;
  double e = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (p.motion[i] == Motion::kFixed) continue;
    const double buoyant_mass = p.mass[i] - rho_f * sphere_volume(p.radius[i]);
    e -= buoyant_mass * setup_.gravity.dot(p.position[i]);
  }
  return e;
}

double DemSystem::elastic_energy() const { return impl_->book.totals().elastic_energy; }
double DemSystem::max_overlap_ratio() const { return impl_->book.totals().max_overlap_ratio; }
std::size_t DemSystem::contact_count() const {
  return impl_->book.totals().pair_contacts + impl_->book.totals().wall_contacts;
}

std::vector<std::pair<std::int64_t, std::int64_t>> DemSystem::contact_pairs() const {
  return impl_->book.contact_pairs();
}

std::vector<std::int64_t> DemSystem::wall_contact_ids() const { return impl_->book.wall_contact_ids(); }

}  // namespace dem
