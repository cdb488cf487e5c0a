// ContactBook: the contacts a DemSystem keeps from one sub-step to the next. It holds the Verlet
// list of candidate pairs (found through the linked cells) with their springs, the (particle,
// wall) slots that may touch with theirs, and the force loops that walk both (contact_forces.cpp).
// The book knows particles by index and, for the history, by id; the caller tells it when the
// particles were re-ordered or appended (sync) and when they may have moved too far (invalidate).
//
// Units: SI (m, kg, s, N, N m, J).
#pragma once

#include <array>
#include <cstdint>
#include <utility>
#include <vector>

#include "contact_models.hpp"
#include "dem/dem.hpp"
#include "neighbor_grid.hpp"
#include "surface_contacts.hpp"

namespace dem {

// The box's periodic axes: the nearest image of a separation.
struct PeriodicBox {
  std::array<bool, 3> periodic{false, false, false};
  Vec3 period{0, 0, 0}, half_period{0, 0, 0};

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
};

// Verlet list of candidate pairs, in CSR form by owner: the candidates of particle i (the smaller
// index of the pair) are [row_start[i], row_start[i+1]), each row sorted by partner index, so the
// order in which contact loads are summed is the same whenever the list was built (a run restarted
// from a checkpoint gives the same bits). A candidate is a pair whose gap was at most
// hold_margin + skin when the list was built; `in_contact` marks those in contact at the last force
// evaluation, and `history` holds their springs (relative to the partner). The partner is stored
// by index (stable until the caller re-orders particles) and by id, the key of the history;
// ContactBook::sync re-keys it when particles are re-ordered or appended.
struct PairContacts {
  std::vector<std::uint32_t> row_start{0};
  std::vector<std::uint32_t> partner;
  std::vector<std::int64_t> partner_id;
  std::vector<ContactHistory> history;
  std::vector<std::uint8_t> in_contact;

  // Grows the arrays for `count` candidates with headroom, so that the rare rebuilds of a
  // fluctuating list stop allocating after the first few.
  void reserve(std::size_t count);
  void clear_rows(std::size_t n_particles);
  // Index of the candidate pair of `owner` with `partner_id` in this list, or -1.
  std::ptrdiff_t find(std::uint32_t owner, std::int64_t partner_id_wanted) const;
};

// What the force loops read besides the book: the system's geometry, surface energies and the
// per-particle data it derives.
struct ContactScene {
  const ContactModel& model;
  const PeriodicBox& box;
  const std::vector<PlaneWall>& walls;
  double pair_surface_energy;                      // [J/m^2]
  const std::vector<double>& wall_surface_energy;  // per wall [J/m^2]
  const std::vector<double>& surface_energy;       // per triangulated surface [J/m^2]
  const std::vector<double>& inv_mass;             // 0 for particles no force moves
  const std::vector<Vec3>& predicted_velocity;     // v(n) + dt a(n), for the normal dashpot
};

// Diagnostics of the last force evaluation.
struct ContactTotals {
  double elastic_energy = 0;     // [J]
  double max_overlap_ratio = 0;  // overlap / min radius
  std::size_t pair_contacts = 0, wall_contacts = 0;
};

class ContactBook {
 public:
  // Sizes the linked cells and the margins for the particles present: a formed pair contact holds
  // up to hold_margin beyond touching, a wall contact up to wall_hold_margin; the skin is a fifth
  // of the largest radius. Invalidates the list.
  void configure(const DemSetup& setup, const std::vector<PlaneWall>& walls, double max_radius, double hold_margin,
                 double wall_hold_margin, std::size_t n_particles);

  // Re-keys the history to the particles' ids after the caller appended, re-ordered or replaced
  // particles. Returns true when it re-keyed (not only appended); throws std::invalid_argument for
  // an id used twice.
  bool sync(const Particles& p, std::size_t n_walls);

  // The list is rebuilt before the next force evaluation.
  void invalidate() { list_valid_ = false; }
  bool list_valid() const { return list_valid_; }
  // Positions at the last build, and the skin: the list holds while every particle is within
  // skin / 2 of where it was.
  const std::vector<Vec3>& build_position() const { return build_position_; }
  double skin() const { return skin_; }

  // Forgets the cached per-contact constants (JKR a0): the radii may have changed.
  void forget_cached_constants();

  // Zeroes the particles' contact loads and sums those of every contact at the current positions
  // and (half-step) velocities, rebuilding the list first if it is not valid; history_dt is the
  // interval over which the springs accumulate (0: re-evaluation only). contact_forces.cpp.
  void evaluate(const ContactScene& scene, Particles& p, double history_dt);
  const ContactTotals& totals() const { return totals_; }

  // A contact by particle index: a pair (owner < partner, springs of the owner relative to the
  // partner) and a particle against a wall.
  struct PairEntry {
    std::uint32_t owner, partner;
    ContactHistory history;
  };
  struct WallEntry {
    std::uint32_t particle, wall;
    ContactHistory history;
  };
  // The contacts in contact, as DemState carries them.
  void export_to(DemState& out, std::size_t n_walls) const;
  // Replaces every contact by `pairs` and `walls` (checked by the caller) of particles `p`.
  // `surface_particle` holds the index of the particle of each of `surfaces`.
  void restore(std::vector<PairEntry> pairs, const std::vector<WallEntry>& walls,
               const std::vector<DemState::SurfaceContact>& surfaces,
               const std::vector<std::uint32_t>& surface_particle, const Particles& p, std::size_t n_walls);

  std::vector<std::pair<std::int64_t, std::int64_t>> contact_pairs() const;
  // Ids of the particles (ascending) in contact with a wall or surface.
  std::vector<std::int64_t> wall_contact_ids() const;
  std::size_t list_builds() const { return list_builds_; }

 private:
  // Rows of `contacts_` holding `pairs` (sorted stably by owner here), all in contact.
  void fill_rows(std::vector<PairEntry>& pairs, const std::vector<std::int64_t>& ids);
  void build(const ContactScene& scene, const Particles& p);
  template <class Model>
  void pair_forces(const Model& model, const ContactScene& scene, Particles& p, double history_dt);
  template <class Model>
  void wall_forces(const Model& model, const ContactScene& scene, Particles& p, double history_dt);

  NeighborGrid grid_;
  double hold_margin_ = 0;  // [m]
  // Verlet list with the contact history. `contacts_` is rebuilt from the linked cells when a
  // particle has moved more than skin / 2 since the last build (then no pair outside the list can
  // have come within hold_margin of touching); a rebuild swaps it into `previous_` and copies the
  // history of the pairs in contact.
  PairContacts contacts_, previous_;
  double skin_ = 0;  // [m]
  // false: rebuild before the next force evaluation. Cleared by configure() and by a sub-step in
  // which some particle has moved more than skin / 2 since the build (two particles that each
  // moved at most skin / 2 closed their gap by at most skin, so the list still holds every pair
  // that can be in contact).
  bool list_valid_ = false;
  std::vector<Vec3> build_position_;          // positions at the last build
  std::size_t list_builds_ = 0;               // diagnostics (rebuild count)
  std::vector<std::int64_t> history_ids_;     // particle ids, by index, that `contacts_` refers to
  std::vector<ContactHistory> wall_history_;  // per (particle, wall): [i * walls + w]
  std::vector<std::uint8_t> wall_in_contact_;
  // The wall counterpart of the Verlet list, rebuilt with it: the slots i * walls + w of free
  // particles whose gap to wall w was at most wall_hold_margin + skin / 2 at the build, or that
  // were in contact (ascending). At every force evaluation a particle is within skin / 2 of where
  // it was at the build (the walls do not move), so no other slot can have touched (a contact
  // that holds beyond touching, up to wall_hold_margin, was in contact: the margin is slack).
  // The slots of a wall not perpendicular to every periodic axis are all kept.
  std::vector<std::size_t> wall_slots_;
  double wall_hold_margin_ = 0;  // largest break_separation of the model against a wall [m]
  // Per wall: its normal has a part along a periodic axis, so a wrap of the position changes
  // the gap without a rebuild and all its slots stay in the list.
  std::vector<std::uint8_t> wall_keeps_all_slots_;
  std::vector<std::pair<std::uint32_t, std::uint32_t>> found_;  // scratch of build()
  SurfaceContacts surfaces_;                                    // triangulated walls
  double surface_reach_ = -1;                                   // the reach the triangle grid was built for [m]
  ContactTotals totals_;
};

}  // namespace dem
