// Discrete element solver for spheres: the physics library behind dem_server.
//
// Units: SI throughout (m, kg, s, N, N m, Pa, J/m^2). The library knows nothing of sockets or
// protobuf; dem_server's codec layer converts protocol messages to the plain structs below.
//
// Model (paper Wang et al. 2023, section 2.3):
//  - Newton-Euler equations for translation and rotation of spheres (Eqs. 15-16), gravity with
//    buoyancy (rho_p - rho_f) V g (Eq. 15), external (hydrodynamic) force and torque held constant
//    over the sub-steps of one coupling step.
//  - Contact model chosen by name (DemSetup::contact_model) from one table
//    (dem_server/src/contact_models.hpp), one file per model:
//      "linear"        linear spring-dashpot normal contact (Eq. 19) with the damping fixed by the
//                      restitution, linear tangential spring with Coulomb limit (linear_contact.hpp)
//      "hertz-mindlin" Hertz normal, Mindlin tangential stiffness, Coulomb limit, non-adhesive
//                      (hertz_mindlin_contact.hpp)
//      "jkr"           JKR adhesive normal contact in Marshall's form (Eq. 20) with sliding,
//                      twisting and rolling resistance (Eqs. 21-23) (jkr_contact.hpp)
//  - Integration: velocity Verlet (kick-drift-kick), second order for position-dependent forces;
//    the tangential springs and dashpots use the half-step velocity, the normal dashpot the
//    predicted full-step velocity v(n) + dt a(n) (see DemSystem::advance in dem.cpp).
//  - Neighbour search: a Verlet list of candidate pairs (skin R_max / 5), rebuilt from linked cells
//    (dem_server/src/neighbor_grid.hpp) when a particle has moved more than half the skin.
//  - Contact history (tangential, rolling and twisting springs, JKR contact radius) keyed by
//    particle ids, or (particle id, wall index).
#pragma once

#include <Eigen/Core>

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "dem/contact_params.hpp"
#include "geometry/mesh.hpp"

namespace dem {

using Vec3 = Eigen::Vector3d;

// A plane wall for particles: points x with (x - point) . normal >= 0 are inside the domain.
// A sphere of radius R at x overlaps the wall by R - (x - point) . normal when that is positive.
struct PlaneWall {
  Vec3 point{0, 0, 0};
  Vec3 normal{0, 0, 1};  // pointing into the domain; normalised by DemSystem, must be non-zero
  // Adhesive contact models only ("jkr"): a wall marked non-adhesive has no surface energy (a
  // Hertz contact); an adhesive one has `surface_energy` [J/m^2] (wall_surface_energy of
  // kContactParams) when given, else that of the particles (contact.surface_energy). The wall has the particles' E and
  // Poisson ratio and an infinite radius, so R* = R of the particle.
  bool adhesive = true;
  std::optional<double> surface_energy = std::nullopt;
};

// The contact parameters (ContactParams), their ranges and defaults, and the contact time:
// dem/contact_params.hpp.

// One entry of the contact model table (for the server's capabilities).
struct ContactModelInfo {
  std::string name;  // value of DemSetup::contact_model
  bool adhesive;     // honours contact.surface_energy > 0 and PlaneWall::surface_energy
};

struct DemSetup {
  Vec3 domain_lo{0, 0, 0};  // axis-aligned domain box [m]
  Vec3 domain_hi{1, 1, 1};
  std::array<bool, 3> periodic{false, false, false};  // periodic particle boundaries per axis
  Vec3 gravity{0, 0, 0};                              // [m/s^2]
  double fluid_density = 0;                           // rho_f for buoyancy [kg/m^3]; 0 = vacuum
  double substep = 0;                                 // DEM time step [s]
  std::string contact_model{kLinear};                 // a name of available_contact_models()
  ContactParams contact;
  std::vector<PlaneWall> walls;
  // Triangulated walls (geometry/mesh.hpp: welded triangles, normals into the fluid, each
  // surface with its own adhesion as PlaneWall's). Static.
  std::vector<geom::Surface> surfaces;
};

enum class Motion : std::uint8_t {
  kFree = 0,        // integrated
  kFixed = 1,       // held in place, velocity and spin kept at zero; exerts contact forces on others
  kPrescribed = 2,  // moves with its given velocity and spin, whatever the loads (validation cases)
};

// One particle as the caller supplies it.
struct ParticleInit {
  std::int64_t id = 0;  // unique within a DemSystem
  double radius = 0;    // [m]
  double density = 0;   // [kg/m^3]
  Vec3 position{0, 0, 0};
  Vec3 velocity{0, 0, 0};
  Vec3 angular_velocity{0, 0, 0};
  Motion motion = Motion::kFree;
};

// Particle states, structure of arrays. Index i is the same particle in every array.
struct Particles {
  std::vector<std::int64_t> id;
  std::vector<double> radius, mass, inertia;  // inertia = (2/5) m r^2
  std::vector<Vec3> position, velocity, angular_velocity;
  std::vector<Vec3> external_force, external_torque;  // held constant over advance()
  std::vector<Vec3> contact_force, contact_torque;    // sum of contact loads at the last sub-step
  std::vector<Motion> motion;
  std::size_t size() const { return id.size(); }
};

// The springs of one contact (the contact history), as DemState carries them.
struct SpringState {
  Vec3 tangential{0, 0, 0};        // sliding spring xi_s of the owner relative to the partner [m]
  Vec3 rolling{0, 0, 0};           // rolling spring xi_R [m]
  double twist = 0;                // twist angle [rad]
  double contact_radius_root = 0;  // JKR: sqrt(a / a0) of the last evaluation (solver warm start)
  double zero_load_radius = 0;     // JKR: a0 [m] (0: not computed yet)
};

// The complete dynamic state of a DemSystem (for checkpoints): with the same setup, restore()
// of a state() gives a system that continues bit for bit as the original would have.
struct DemState {
  Particles particles;  // every array, in the system's order (contact forces of the last evaluation)
  std::int64_t substep_count = 0;
  struct Pair {                           // a particle-particle contact; springs of `owner` relative to `partner`
    std::int64_t owner = 0, partner = 0;  // ids
    SpringState spring;
  };
  struct Wall {                 // a particle-wall contact
    std::int64_t particle = 0;  // id
    std::uint32_t wall = 0;     // index into DemSetup::walls
    SpringState spring;
  };
  struct SurfaceContact {       // a particle-surface contact (triangulated walls)
    std::int64_t particle = 0;  // id
    std::uint32_t surface = 0;  // index into DemSetup::surfaces
    Vec3 normal{0, 0, 0};       // unit, towards the particle, at the last evaluation
    SpringState spring;
  };
  std::vector<Pair> pairs;
  std::vector<Wall> walls;
  std::vector<SurfaceContact> surface_contacts;
};

// The first quantity DemSystem derives from particle `p` in `setup` that is not finite and in
// range, named after the input that causes it: the volume (radius), the mass and moment of inertia
// (density, or radius where the radius alone is out of range; both must be normal numbers: their
// inverses are taken), the buoyancy factor 1 - rho_f V / m (density), the weight, the acceleration
// of gravity and buoyancy and the potential energy in the box (gravity), and, unless the particle is fixed,
// the kinetic energy of its velocity and of its spin (velocity, angular_velocity). nullopt when all
// are. The radius and density must be finite and > 0 (add_particle checks them first).
std::optional<DerivedProblem> particle_problem(const DemSetup& setup, const ParticleInit& p);

class DemSystem {
 public:
  // Throws std::invalid_argument naming the parameter for a bad setup (non-positive step, ...).
  explicit DemSystem(const DemSetup& setup);
  ~DemSystem();
  DemSystem(const DemSystem& other);  // deep copy, contact history included
  DemSystem& operator=(const DemSystem& other);
  DemSystem(DemSystem&&) noexcept;
  DemSystem& operator=(DemSystem&&) noexcept;

  // Throws std::invalid_argument for non-positive radius or density, a position outside the domain,
  // a duplicate id, a particle too large for a periodic axis (its length must be at least two
  // largest diameters so that a pair touches through one periodic image only), a derived quantity
  // out of range (particle_problem), or a contact of the particle with a wall, or with another, in
  // which the model would compute a number that is not finite (ContactLaw::range_problem).
  void add_particle(const ParticleInit& p);

  // Loads held constant over the next advance(); sizes must equal particles().size().
  void set_external_loads(const std::vector<Vec3>& force, const std::vector<Vec3>& torque);

  // Advances `substeps` steps of setup.substep. Periodic axes wrap positions into [lo, hi).
  // advance(0) only evaluates the contact forces and diagnostics of the current state.
  void advance(std::int64_t substeps);

  std::int64_t substep_count() const { return substep_count_; }
  const Particles& particles() const { return particles_; }
  // For restoring states (tests, checkpoints). Calling it marks the forces stale: the next
  // advance() re-evaluates them (keeping the contact history, which is keyed by ids) first.
  Particles& mutable_particles() {
    forces_valid_ = false;
    return particles_;
  }
  const DemSetup& setup() const { return setup_; }

  // Diagnostics. Kinetic and potential energy are of the current state; the contact quantities
  // are those of the last force evaluation (the current positions after advance()).
  double kinetic_energy() const;    // translational + rotational [J]
  double potential_energy() const;  // -(m - rho_f V) g . x summed over free particles [J]
  // Stored in the contact springs [J]: normal, tangential, and for "jkr" twisting and rolling;
  // the JKR normal part is the work of the elastic-adhesive force since the contact formed at
  // zero overlap (negative in the adhesive well), so K + U + elastic does not increase.
  double elastic_energy() const;
  // Max over contacts of overlap / min radius; a JKR contact held in tension has overlap < 0.
  double max_overlap_ratio() const;
  // Active particle-particle + particle-wall contacts (JKR: including those held in tension).
  std::size_t contact_count() const;
  // Ids of the particle pairs in contact, each pair once as (smaller id, larger id), sorted.
  std::vector<std::pair<std::int64_t, std::int64_t>> contact_pairs() const;
  // Ids of the particles in contact with a wall or surface (JKR: also held in tension), sorted.
  std::vector<std::int64_t> wall_contact_ids() const;

  // Checkpoints. restore() replaces the particles, clock and contact history; it throws
  // std::invalid_argument (leaving the system unchanged) for arrays of unequal length, duplicate
  // or unknown ids, or a wall index beyond the setup's walls. The contact forces in the state are
  // taken as they are (no re-evaluation), so the next advance() starts from exactly them.
  DemState state() const;
  void restore(const DemState& state);

  // sqrt(m_min / k_N) for a linear stiffness k_N; throws for non-positive arguments. The step
  // limit of any model: contact_time() (dem/contact_params.hpp).
  static double contact_time_scale(double min_mass, double normal_stiffness);

  // The contact models this library implements, in the order of the model table.
  static std::vector<ContactModelInfo> available_contact_models();

 private:
  void prepare();          // refresh derived data and forces after construction or state changes
  void refresh_derived();  // the derived per-particle data, grid and history keys of prepare()
  void compute_forces(double history_dt);

  DemSetup setup_;
  Particles particles_;
  std::int64_t substep_count_ = 0;
  bool forces_valid_ = false;
  // Derived per-particle data, linked cells, contact history, contact model: dem.cpp.
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace dem
