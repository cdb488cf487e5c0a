// DemSystem: validation, the sub-step loop (velocity Verlet), contact detection and contact
// history. The contact law itself lives in one file per model, listed in one table
// (contact_models.hpp); the force loops below are templates over the model, dispatched once per
// sub-step through std::variant, so the per-contact call is static and inlined.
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

#include "contact_models.hpp"
#include "neighbor_grid.hpp"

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

// Verlet list of candidate pairs, in CSR form by owner: the candidates of particle i (the smaller
// index of the pair) are [row_start[i], row_start[i+1]), each row sorted by partner index, so the
// order in which contact loads are summed is the same whenever the list was built (a run restarted
// from a checkpoint gives the same bits). A candidate is a pair whose gap was at most
// hold_margin + skin when the list was built; `in_contact` marks those in contact at the last force
// evaluation, and `history` holds their springs (relative to the partner). The partner is stored
// by index (stable until the caller re-orders particles) and by id, the key of the history;
// DemSystem::Impl::sync_history re-keys it when particles are re-ordered or appended.
struct PairContacts {
  std::vector<std::uint32_t> row_start{0};
  std::vector<std::uint32_t> partner;
  std::vector<std::int64_t> partner_id;
  std::vector<ContactHistory> history;
  std::vector<std::uint8_t> in_contact;

  // Grows the arrays for `count` candidates with headroom, so that the rare rebuilds of a
  // fluctuating list stop allocating after the first few.
  void reserve(std::size_t count) {
    if (partner.capacity() >= count) return;
    const std::size_t want = count + count / 2 + 64;
    partner.reserve(want);
    partner_id.reserve(want);
    history.reserve(want);
    in_contact.reserve(want);
  }

  void clear_rows(std::size_t n_particles) {
    row_start.assign(n_particles + 1, 0);
    partner.clear();
    partner_id.clear();
    history.clear();
    in_contact.clear();
  }

  // Index of the candidate pair of `owner` with `partner_id` in this list, or -1.
  std::ptrdiff_t find(std::uint32_t owner, std::int64_t partner_id_wanted) const {
    if (owner + 1 >= row_start.size()) return -1;
    for (std::uint32_t q = row_start[owner]; q < row_start[owner + 1]; ++q) {
      if (partner_id[q] == partner_id_wanted) return q;
    }
    return -1;
  }
};

struct DemSystem::Impl {
  ContactModel model;                       // one alternative per model file (contact_models.hpp)
  std::optional<ContactLaw> law;            // the same model, for the range checks of add_particle
  double pair_surface_energy = 0;           // gamma of particle-particle contacts [J/m^2]
  std::vector<double> wall_surface_energy;  // gamma per wall (0: non-adhesive) [J/m^2]
  // How far beyond touching a formed pair contact may hold (largest break_separation of the
  // model over the particles present) [m]; widens the linked cells and the pair search.
  double hold_margin = 0;
  NeighborGrid grid;
  std::array<bool, 3> periodic{false, false, false};
  Vec3 period{0, 0, 0}, half_period{0, 0, 0};
  std::vector<PlaneWall> walls;

  // Derived per-particle data, refreshed by DemSystem::prepare().
  std::vector<double> inv_mass, inv_inertia;  // 0 for fixed particles
  std::vector<double> buoyancy_factor;        // 1 - rho_f / rho_p: (m - rho_f V) g = m g factor
  double max_radius = 0;
  std::unordered_set<std::int64_t> ids;

  // Verlet list with the contact history. `contacts` is rebuilt from the linked cells when a
  // particle has moved more than skin / 2 since the last build (then no pair outside the list can
  // have come within hold_margin of touching); a rebuild swaps it into `previous` and copies the
  // history of the pairs in contact.
  PairContacts contacts, previous;
  double skin = 0;  // [m]
  // false: rebuild before the next force evaluation. Cleared by prepare() and by a sub-step in
  // which some particle has moved more than skin / 2 since the build (two particles that each
  // moved at most skin / 2 closed their gap by at most skin, so the list still holds every pair
  // that can be in contact).
  bool list_valid = false;
  std::vector<Vec3> build_position;          // positions at the last build
  std::size_t list_builds = 0;               // diagnostics (rebuild count)
  std::size_t pair_contacts = 0;             // pairs in contact at the last force evaluation
  std::vector<std::int64_t> history_ids;     // particle ids, by index, that `contacts` refers to
  std::vector<ContactHistory> wall_history;  // per (particle, wall): [i * walls + w]
  std::vector<std::uint8_t> wall_in_contact;
  // The wall counterpart of the Verlet list, rebuilt with it: the slots i * walls + w of free
  // particles whose gap to wall w was at most wall_hold_margin + skin / 2 at the build, or that
  // were in contact (ascending). At every force evaluation a particle is within skin / 2 of where
  // it was at the build (the walls do not move), so no other slot can have touched (a contact
  // that holds beyond touching, up to wall_hold_margin, was in contact: the margin is slack).
  // The slots of a wall not perpendicular to every periodic axis are all kept (build_pair_list).
  std::vector<std::size_t> wall_slots;
  double wall_hold_margin = 0;  // largest break_separation of the model against a wall [m]
  // Per wall: its normal has a part along a periodic axis, so a wrap of the position changes
  // the gap without a rebuild and all its slots stay in the list.
  std::vector<std::uint8_t> wall_keeps_all_slots;

  // Predicted full-step velocities v(n) + dt a(n) for the normal dashpot (DemSystem::advance).
  std::vector<Vec3> predicted_velocity;

  // Scratch buffers (kept to avoid allocation in the sub-step loop).
  std::vector<std::pair<std::uint32_t, std::uint32_t>> found;

  // Diagnostics of the last force evaluation.
  double elastic_energy = 0;
  double max_overlap_ratio = 0;
  std::size_t wall_contacts = 0;

  Vec3 minimum_image(Vec3 d) const {
    for (int a = 0; a < 3; ++a) {
      if (!periodic[a]) continue;
      if (d[a] > half_period[a]) {
        d[a] -= period[a];
      } else if (d[a] < -half_period[a]) {
        d[a] += period[a];
      }
    }
    return d;
  }

  void sync_history(const Particles& p);
  void build_pair_list(const Particles& p);

  template <class Model>
  void pair_forces(const Model& model, Particles& p, double history_dt);
  template <class Model>
  void wall_forces(const Model& model, Particles& p, double history_dt);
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
    if (wall.surface_energy) {
      const double gamma = *wall.surface_energy;
      const ContactParamInfo& declared = contact_parameter("wall_surface_energy");
      if (!declared.range.contains(gamma)) {
        fail("walls[", w, "]: surface_energy must be ", declared.range.text(declared.unit), " (got ", gamma, ")");
      }
      if (!adhesive && gamma != 0) {
        fail("walls[", w, "]: surface_energy > 0 needs an adhesive contact model; '", setup.contact_model,
             "' is not adhesive (got ", gamma, ")");
      }
    }
    impl_->wall_surface_energy.push_back(wall.adhesive ? wall.surface_energy.value_or(c.surface_energy) : 0.0);
  }
  impl_->pair_surface_energy = c.surface_energy;
  impl_->law = ContactLaw(setup.contact_model, c);

  impl_->periodic = setup.periodic;
  impl_->period = setup.domain_hi - setup.domain_lo;
  impl_->half_period = 0.5 * impl_->period;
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
  for (ContactHistory& h : impl_->contacts.history) h.zero_load_radius = 0;
  for (ContactHistory& h : impl_->wall_history) h.zero_load_radius = 0;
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
      const double lo = setup_.domain_lo[a], len = m.period[a];
      double& x = p.position[i][a];
      x -= len * std::floor((x - lo) / len);
      if (x >= setup_.domain_hi[a]) x = lo;
    }
  }
  m.predicted_velocity = p.velocity;
  // break_separation grows with R* and gamma: R* = max_radius bounds it for every pair.
  m.hold_margin = std::visit(
      [&](const auto& model) { return model.break_separation(m.max_radius, m.pair_surface_energy); }, m.model);
  m.wall_keeps_all_slots.assign(m.walls.size(), 0);
  for (std::size_t w = 0; w < m.walls.size(); ++w)
    for (int a = 0; a < 3; ++a)
      if (setup_.periodic[static_cast<std::size_t>(a)] && m.walls[w].normal[a] != 0) m.wall_keeps_all_slots[w] = 1;
  m.wall_hold_margin = 0;
  for (const double gamma : m.wall_surface_energy)
    m.wall_hold_margin =
        std::max(m.wall_hold_margin,
                 std::visit([&](const auto& model) { return model.break_separation(m.max_radius, gamma); }, m.model));
  // Skin of the Verlet list: a fifth of the largest radius (tuned with bench/bench_dem: a thicker
  // skin rebuilds less often but carries more candidates that are not in contact).
  m.skin = 0.2 * m.max_radius;
  m.grid.configure(setup_.domain_lo, setup_.domain_hi, setup_.periodic, 2.0 * m.max_radius + m.hold_margin + m.skin, n);
  m.sync_history(p);
  m.list_valid = false;
}

namespace {

SpringState to_spring(const ContactHistory& h) {
  return {h.tangential_displacement, h.rolling_displacement, h.twist_angle, h.contact_radius_root, h.zero_load_radius};
}

ContactHistory from_spring(const SpringState& s) {
  ContactHistory h;
  h.tangential_displacement = s.tangential;
  h.rolling_displacement = s.rolling;
  h.twist_angle = s.twist;
  h.contact_radius_root = s.contact_radius_root;
  h.zero_load_radius = s.zero_load_radius;
  return h;
}

}  // namespace

DemState DemSystem::state() const {
  const Impl& m = *impl_;
  DemState out;
  out.particles = particles_;
  out.substep_count = substep_count_;
  const PairContacts& c = m.contacts;
  for (std::size_t i = 0; i + 1 < c.row_start.size() && i < m.history_ids.size(); ++i) {
    for (std::uint32_t k = c.row_start[i]; k < c.row_start[i + 1]; ++k) {
      if (c.in_contact[k]) out.pairs.push_back({m.history_ids[i], c.partner_id[k], to_spring(c.history[k])});
    }
  }
  const std::size_t nw = m.walls.size();
  for (std::size_t i = 0; i < m.history_ids.size() && nw > 0; ++i) {
    for (std::size_t w = 0; w < nw; ++w) {
      if (m.wall_in_contact[i * nw + w]) {
        out.walls.push_back({m.history_ids[i], static_cast<std::uint32_t>(w), to_spring(m.wall_history[i * nw + w])});
      }
    }
  }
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
  struct Entry {
    std::uint32_t owner, partner;
    ContactHistory history;
  };
  std::vector<Entry> entries;
  entries.reserve(s.pairs.size());
  for (const DemState::Pair& e : s.pairs) {
    Entry entry{lookup(e.owner), lookup(e.partner), from_spring(e.spring)};
    if (entry.owner > entry.partner) {
      std::swap(entry.owner, entry.partner);
      entry.history = entry.history.seen_from_partner();
    }
    entries.push_back(entry);
  }
  // Validated: replace the state.
  Impl& m = *impl_;
  particles_ = p;
  substep_count_ = s.substep_count;
  m.ids.clear();
  for (std::size_t i = 0; i < n; ++i) m.ids.insert(p.id[i]);
  std::stable_sort(entries.begin(), entries.end(), [](const Entry& a, const Entry& b) { return a.owner < b.owner; });
  m.contacts.clear_rows(n);
  for (const Entry& e : entries) {
    ++m.contacts.row_start[e.owner + 1];
    m.contacts.partner.push_back(e.partner);
    m.contacts.partner_id.push_back(p.id[e.partner]);
    m.contacts.history.push_back(e.history);
    m.contacts.in_contact.push_back(1);
  }
  for (std::size_t i = 0; i < n; ++i) m.contacts.row_start[i + 1] += m.contacts.row_start[i];
  m.wall_history.assign(n * nw, ContactHistory{});
  m.wall_in_contact.assign(n * nw, 0);
  for (const DemState::Wall& w : s.walls) {
    const std::size_t slot = index[w.particle] * nw + w.wall;
    m.wall_history[slot] = from_spring(w.spring);
    m.wall_in_contact[slot] = 1;
  }
  m.history_ids = p.id;
  m.pair_contacts = entries.size();
  m.wall_contacts = s.walls.size();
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
  const double limit2 = 0.25 * m.skin * m.skin;
  auto first_kick_and_drift = [&]() {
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
          x[a] -= m.period[a];
        } else if (x[a] < lo) {
          x[a] += m.period[a];
        }
        if (!(x[a] >= lo && x[a] < hi)) {  // moved more than a period, or rounded onto hi
          x[a] -= m.period[a] * std::floor((x[a] - lo) / m.period[a]);
          if (!(x[a] < hi)) x[a] = lo;
        }
      }
      if (m.list_valid) moved2 = std::max(moved2, m.minimum_image(x - m.build_position[i]).squaredNorm());
    }
    if (moved2 > limit2) m.list_valid = false;  // some pair may have come within reach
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

// ---------------------------------------------------------------------------------------------
// Contact detection and history

void DemSystem::Impl::sync_history(const Particles& p) {
  const std::size_t n = p.size(), nw = walls.size();
  if (history_ids == p.id) return;
  const bool appended = history_ids.size() <= n && std::equal(history_ids.begin(), history_ids.end(), p.id.begin());
  if (appended) {  // new particles without contacts yet
    contacts.row_start.resize(n + 1, contacts.row_start.back());
    wall_history.resize(n * nw);
    wall_in_contact.resize(n * nw, 0);
    history_ids = p.id;
    return;
  }
  // The caller re-ordered or replaced particles: re-key the history by id.
  std::unordered_map<std::int64_t, std::uint32_t> index;
  index.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    if (!index.emplace(p.id[i], static_cast<std::uint32_t>(i)).second) {
      fail("particle ", p.id[i], ": id is used by more than one particle");
    }
  }
  ids.clear();
  for (std::size_t i = 0; i < n; ++i) ids.insert(p.id[i]);

  struct Entry {
    std::uint32_t owner, partner;
    ContactHistory history;
  };
  std::vector<Entry> entries;
  for (std::size_t r = 0; r + 1 < contacts.row_start.size(); ++r) {
    const auto owner = index.find(history_ids[r]);
    if (owner == index.end()) continue;
    for (std::uint32_t k = contacts.row_start[r]; k < contacts.row_start[r + 1]; ++k) {
      if (!contacts.in_contact[k]) continue;  // only pairs in contact carry history
      const auto partner = index.find(contacts.partner_id[k]);
      if (partner == index.end()) continue;
      Entry e{owner->second, partner->second, contacts.history[k]};
      if (e.owner > e.partner) {  // the history is of the owner relative to the partner
        std::swap(e.owner, e.partner);
        e.history = e.history.seen_from_partner();
      }
      entries.push_back(e);
    }
  }
  std::stable_sort(entries.begin(), entries.end(), [](const Entry& a, const Entry& b) { return a.owner < b.owner; });
  contacts.clear_rows(n);
  for (const Entry& e : entries) {
    ++contacts.row_start[e.owner + 1];
    contacts.partner.push_back(e.partner);
    contacts.partner_id.push_back(p.id[e.partner]);
    contacts.history.push_back(e.history);
    contacts.in_contact.push_back(1);
  }
  for (std::size_t i = 0; i < n; ++i) contacts.row_start[i + 1] += contacts.row_start[i];

  std::vector<ContactHistory> wall_h(n * nw);
  std::vector<std::uint8_t> wall_on(n * nw, 0);
  for (std::size_t r = 0; r < history_ids.size() && nw > 0; ++r) {
    const auto owner = index.find(history_ids[r]);
    if (owner == index.end()) continue;
    for (std::size_t w = 0; w < nw; ++w) {
      wall_h[owner->second * nw + w] = wall_history[r * nw + w];
      wall_on[owner->second * nw + w] = wall_in_contact[r * nw + w];
    }
  }
  wall_history.swap(wall_h);
  wall_in_contact.swap(wall_on);
  history_ids = p.id;
}

// Builds `contacts` from the linked cells: every pair (at least one of them free) whose gap is at
// most hold_margin + skin, in CSR order by owner, rows sorted by partner; the pairs in contact in
// the previous list keep their history and their in-contact mark.
void DemSystem::Impl::build_pair_list(const Particles& p) {
  const std::size_t n = p.size();
  grid.bin(p.position);
  found.clear();
  const double extra = hold_margin + skin;
  grid.for_each_candidate_pair([&](std::uint32_t i, std::uint32_t j) {
    if (inv_mass[i] == 0 && inv_mass[j] == 0) return;  // two fixed particles: no effect
    const Vec3 d = minimum_image(p.position[i] - p.position[j]);
    const double range = p.radius[i] + p.radius[j] + extra;
    if (d.squaredNorm() <= range * range) found.emplace_back(std::min(i, j), std::max(i, j));
  });
  std::sort(found.begin(), found.end());
  if (found.capacity() < found.size() + found.size() / 2) found.reserve(found.size() * 2 + 64);

  std::swap(contacts, previous);
  contacts.row_start.assign(n + 1, 0);
  for (const auto& [i, j] : found) ++contacts.row_start[i + 1];
  for (std::size_t i = 0; i < n; ++i) contacts.row_start[i + 1] += contacts.row_start[i];
  const std::size_t count = found.size();
  contacts.reserve(count);
  contacts.partner.resize(count);
  contacts.partner_id.resize(count);
  contacts.history.resize(count);
  contacts.in_contact.resize(count);
  for (std::size_t k = 0; k < count; ++k) {  // `found` is sorted: k is the CSR slot
    const auto [i, j] = found[k];
    const std::int64_t partner_id = p.id[j];
    contacts.partner[k] = j;
    contacts.partner_id[k] = partner_id;
    const std::ptrdiff_t q = previous.find(i, partner_id);
    const bool touching = q >= 0 && previous.in_contact[static_cast<std::size_t>(q)];
    contacts.in_contact[k] = touching ? 1 : 0;
    contacts.history[k] = touching ? previous.history[static_cast<std::size_t>(q)] : ContactHistory{};
  }
  wall_slots.clear();
  const std::size_t nw = walls.size();
  for (std::size_t i = 0; i < n; ++i) {
    if (inv_mass[i] == 0) continue;  // a fixed particle against a wall has no effect
    for (std::size_t w = 0; w < nw; ++w) {
      const std::size_t slot = i * nw + w;
      const double gap = (p.position[i] - walls[w].point).dot(walls[w].normal) - p.radius[i];
      if (wall_keeps_all_slots[w] || gap <= wall_hold_margin + 0.5 * skin || wall_in_contact[slot])
        wall_slots.push_back(slot);
    }
  }
  build_position = p.position;
  list_valid = true;
  ++list_builds;
}

template <class Model>
void DemSystem::Impl::pair_forces(const Model& model, Particles& p, double history_dt) {
  const std::size_t n = p.size();
  pair_contacts = 0;
  for (std::uint32_t i = 0; i < n; ++i) {
    const double ri = p.radius[i];
    const Vec3 xi = p.position[i];
    for (std::uint32_t k = contacts.row_start[i]; k < contacts.row_start[i + 1]; ++k) {
      const std::uint32_t j = contacts.partner[k];
      const double rj = p.radius[j];
      const Vec3 d = minimum_image(xi - p.position[j]);
      const double reach = ri + rj;
      const double dist2 = d.squaredNorm();
      // In contact when the spheres overlap, or, for a contact formed earlier, while the gap is
      // at most the model's break_separation (adhesive models: delta >= -delta_C).
      if (!(dist2 < reach * reach)) {
        bool holds = false;
        if (contacts.in_contact[k] && hold_margin > 0 && dist2 <= (reach + hold_margin) * (reach + hold_margin)) {
          const double gap = std::sqrt(dist2) - reach;
          holds = gap <= model.break_separation(ri * rj / reach, pair_surface_energy);
        }
        if (!holds) {
          if (contacts.in_contact[k]) {  // the contact ends: its springs are dropped
            contacts.in_contact[k] = 0;
            contacts.history[k] = ContactHistory{};
          }
          continue;
        }
      }
      if (!contacts.in_contact[k]) {  // a new contact starts with unstretched springs
        contacts.in_contact[k] = 1;
        contacts.history[k] = ContactHistory{};
      }
      ++pair_contacts;
      const double dist = std::sqrt(dist2);
      const Vec3 normal = dist > 0 ? Vec3(d / dist) : Vec3::UnitZ();  // from j towards i
      ContactKinematics c;
      c.normal = normal;
      c.overlap = ri + rj - dist;
      // Contact point x_i - r_i n on i, x_j + r_j n on j.
      c.relative_velocity =
          p.velocity[i] - p.velocity[j] - (ri * p.angular_velocity[i] + rj * p.angular_velocity[j]).cross(normal);
      c.normal_velocity = (predicted_velocity[i] - predicted_velocity[j]).dot(normal);
      c.reduced_mass = 1.0 / (inv_mass[i] + inv_mass[j]);
      c.twist_rate = 0.5 * (p.angular_velocity[i] + p.angular_velocity[j]).dot(normal);
      c.effective_radius = ri * rj / (ri + rj);
      c.relative_angular_velocity = p.angular_velocity[i] - p.angular_velocity[j];
      c.surface_energy = pair_surface_energy;
      const ContactLoad load = model(c, history_dt, contacts.history[k]);
      const Vec3 force = load.normal_force + load.tangential_force;
      const Vec3 n_cross_ft = normal.cross(load.tangential_force);
      p.contact_force[i] += force;
      p.contact_force[j] -= force;
      p.contact_torque[i] -= ri * n_cross_ft;  // (-r_i n) x F_t
      p.contact_torque[j] -= rj * n_cross_ft;  // (r_j n) x (-F_t)
      if constexpr (Model::kResistsRollingAndTwisting) {
        p.contact_torque[i] += load.resistance_torque;
        p.contact_torque[j] -= load.resistance_torque;
      }
      elastic_energy += load.elastic_energy;
      max_overlap_ratio = std::max(max_overlap_ratio, c.overlap / std::min(ri, rj));
    }
  }
}

template <class Model>
void DemSystem::Impl::wall_forces(const Model& model, Particles& p, double history_dt) {
  const std::size_t nw = walls.size();
  for (const std::size_t slot : wall_slots) {  // (particle, wall) in the order i, w
    const std::size_t i = slot / nw, w = slot % nw;
    const double r = p.radius[i];
    const Vec3& normal = walls[w].normal;  // from the wall towards the particle
    const double overlap = r - (p.position[i] - walls[w].point).dot(normal);
    const double gamma = wall_surface_energy[w];
    // In contact when overlapping, or, once formed, while the gap is within the model's
    // break_separation (adhesive walls: delta >= -delta_C).
    const double hold = wall_in_contact[slot] ? model.break_separation(r, gamma) : 0.0;
    if (!(overlap > 0) && !(hold > 0 && -overlap <= hold)) {
      // History dropped when the contact ends (a slot out of contact holds the default history:
      // nothing else writes it).
      if (wall_in_contact[slot]) {
        wall_in_contact[slot] = 0;
        wall_history[slot] = ContactHistory{};
      }
      continue;
    }
    ContactKinematics c;
    c.normal = normal;
    c.overlap = overlap;
    c.relative_velocity = p.velocity[i] - r * p.angular_velocity[i].cross(normal);
    c.normal_velocity = predicted_velocity[i].dot(normal);
    c.reduced_mass = p.mass[i];
    c.twist_rate = 0.5 * p.angular_velocity[i].dot(normal);
    c.effective_radius = r;
    c.relative_angular_velocity = p.angular_velocity[i];
    c.surface_energy = gamma;
    const ContactLoad load = model(c, history_dt, wall_history[slot]);
    p.contact_force[i] += load.normal_force + load.tangential_force;
    p.contact_torque[i] -= r * normal.cross(load.tangential_force);
    if constexpr (Model::kResistsRollingAndTwisting) {
      p.contact_torque[i] += load.resistance_torque;
    }
    wall_in_contact[slot] = 1;
    ++wall_contacts;
    elastic_energy += load.elastic_energy;
    max_overlap_ratio = std::max(max_overlap_ratio, overlap / r);
  }
}

// Contact forces and torques at the current positions and (half-step) velocities; history_dt is
// the interval over which the history springs accumulate (0: re-evaluation only).
void DemSystem::compute_forces(double history_dt) {
  Impl& m = *impl_;
  Particles& p = particles_;
  std::fill(p.contact_force.begin(), p.contact_force.end(), Vec3::Zero());
  std::fill(p.contact_torque.begin(), p.contact_torque.end(), Vec3::Zero());
  m.elastic_energy = 0;
  m.max_overlap_ratio = 0;
  m.wall_contacts = 0;
  std::visit(
      [&](const auto& model) {
        if (!m.list_valid) m.build_pair_list(p);
        m.pair_forces(model, p, history_dt);
        m.wall_forces(model, p, history_dt);
      },
      m.model);
}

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

double DemSystem::elastic_energy() const { return impl_->elastic_energy; }
double DemSystem::max_overlap_ratio() const { return impl_->max_overlap_ratio; }
std::size_t DemSystem::contact_count() const { return impl_->pair_contacts + impl_->wall_contacts; }

std::vector<std::pair<std::int64_t, std::int64_t>> DemSystem::contact_pairs() const {
  const PairContacts& c = impl_->contacts;
  const std::vector<std::int64_t>& ids = impl_->history_ids;
  std::vector<std::pair<std::int64_t, std::int64_t>> pairs;
  for (std::size_t i = 0; i + 1 < c.row_start.size(); ++i) {
    for (std::uint32_t k = c.row_start[i]; k < c.row_start[i + 1]; ++k) {
      if (!c.in_contact[k]) continue;
      pairs.emplace_back(std::min(ids[i], c.partner_id[k]), std::max(ids[i], c.partner_id[k]));
    }
  }
  std::sort(pairs.begin(), pairs.end());
  return pairs;
}

}  // namespace dem
