// SurfaceContacts: particles against triangulated walls (DemSetup::surfaces), their candidate
// triangles and the springs of each contact.
//
// A particle may touch several triangles of one surface at once. Where the surface is smooth it
// has one contact: the touches are reduced to the local minima of the distance over the
// surface (face touches; an edge touch only where the particle lies in the edge's normal cone,
// i.e. not over the neighbouring face; a vertex touch only in the vertex's cone), and a feature
// reported by each of the triangles sharing it counts once. In a concave corner the particle has
// one contact per face. The adjacency is that of the welded vertices, with vertices on opposite
// faces of a periodic axis taken as one, so a surface that runs across a periodic box stays
// smooth across it. The springs of a contact are carried from one evaluation to the next by
// matching its normal with the contacts the particle had on that surface (a contact rolling from
// triangle to triangle keeps them).
//
// Candidates are found as for the planes: at each Verlet-list build, the (triangle, periodic
// image) pairs within hold margin + skin / 2 of each free particle, from a grid of the triangles
// (built once: the walls do not move).
//
// Units: SI.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "contact_models.hpp"
#include "dem/dem.hpp"
#include "geometry/closest_point.hpp"

namespace dem {

// A contact's springs as DemState carries them, and back.
inline SpringState to_spring_state(const ContactHistory& h) {
  return {h.tangential_displacement, h.rolling_displacement, h.twist_angle, h.contact_radius_root, h.zero_load_radius};
}
inline ContactHistory from_spring_state(const SpringState& s) {
  ContactHistory h;
  h.tangential_displacement = s.tangential;
  h.rolling_displacement = s.rolling;
  h.twist_angle = s.twist;
  h.contact_radius_root = s.contact_radius_root;
  h.zero_load_radius = s.zero_load_radius;
  return h;
}

class SurfaceContacts {
 public:
  static constexpr std::size_t kMaxPerParticle = 6;  // contacts a particle keeps with all surfaces

  // One contact of a particle: the surface, the unit normal towards the particle at the last
  // evaluation, and its springs.
  struct Slot {
    std::uint32_t surface = 0;
    Vec3 normal{0, 0, 0};
    ContactHistory history;
    std::uint32_t face = kNone;   // the triangle of its face touch at the last evaluation, or kNone
    std::uint8_t face_image = 0;  // and the periodic image of it that the candidates hold
  };
  static constexpr std::uint32_t kNone = 0xffffffffu;

  // Flattens the surfaces, builds their adjacency and the triangle grid over the box.
  void configure(const DemSetup& setup, double reach);
  bool empty() const { return triangles_.empty(); }
  // Particle i holds a contact with some surface (JKR: including one held in tension).
  bool touching(std::size_t i) const { return i < count_.size() && count_[i] > 0; }
  std::size_t triangle_count() const { return triangles_.size(); }

  // The candidates of every free particle (inv_mass != 0) within `reach_extra` beyond touching;
  // a formed contact holds up to `hold_margin` beyond touching.
  void build(const Particles& p, const std::vector<double>& inv_mass, double reach_extra, double hold_margin);

  // Forces of every contact of particle with the surfaces, added to p.contact_force/torque.
  void evaluate(const ContactModel& model, const std::vector<double>& surface_energy,
                const std::vector<Vec3>& predicted_velocity, Particles& p, double history_dt, double& elastic_energy,
                double& max_overlap_ratio, std::size_t& contacts);

  // Re-keys the slots after the particles were re-ordered: new_index[old] (or -1: gone).
  void remap(const std::vector<std::int64_t>& new_index, std::size_t n_particles);
  void resize(std::size_t n_particles);
  void forget_cached_constants();
  void export_to(DemState& out, const std::vector<std::int64_t>& ids) const;
  // Replaces the slots; `particle` holds the index of each state contact's particle.
  void restore(const std::vector<DemState::SurfaceContact>& contacts, const std::vector<std::uint32_t>& particle,
               std::size_t n_particles);

 private:
  struct Tri {
    std::array<Vec3, 3> corner;
    Vec3 normal;  // unit, into the fluid
    std::uint32_t surface;
    std::array<std::uint32_t, 3> vertex{};              // topological vertex ids
    std::array<std::int32_t, 3> neighbour{-1, -1, -1};  // across edge k (corner k to k + 1)
    std::array<Vec3, 3> into;  // per edge k: in the plane, perpendicular to it, into this triangle
    // The flat patch it belongs to: the triangles of one surface joined by edges and lying in one
    // plane (to rounding). Beside a face touch, a touch of another triangle of its patch is never
    // a local minimum of the distance, so it is not evaluated.
    std::uint32_t patch = 0;
  };
  struct Touch {
    std::uint32_t tri;
    geom::Feature feature;
    Vec3 normal;
    double distance;  // centre to surface (signed for a face)
    std::uint8_t image;
  };
  void bin_triangles(const DemSetup& setup, double reach);
  void build_adjacency(const DemSetup& setup);
  void find_patches();
  void home(std::size_t i);
  bool keeps(const Touch& t, const std::vector<Touch>& all) const;
  // The projection of xs onto the triangle's plane lies in the triangle (its rim included): a
  // face touch, by the one test both of particle_forces' paths use.
  static bool over_face(const Tri& t, const Vec3& xs) {
    return (xs - t.corner[0]).dot(t.into[0]) >= 0 && (xs - t.corner[1]).dot(t.into[1]) >= 0 &&
           (xs - t.corner[2]).dot(t.into[2]) >= 0;
  }
  template <class Model>
  void particle_forces(const Model& model, const std::vector<double>& surface_energy, const Vec3& predicted,
                       Particles& p, std::size_t i, double history_dt, double& elastic_energy,
                       double& max_overlap_ratio, std::size_t& contacts);

  std::vector<Tri> triangles_;
  std::vector<std::uint32_t> vertex_start_, vertex_tris_;  // topological vertex -> incident triangles
  std::vector<Vec3> image_shift_;                          // periodic images: shift subtracted from x
  std::array<bool, 3> periodic_{false, false, false};
  Vec3 period_{0, 0, 0};
  // Positions at the candidate search: a particle that has wrapped across a periodic face since
  // is taken back to the image near it, to which the candidates' shifts refer.
  std::vector<Vec3> build_x_;
  // Grid of (triangle, image) entries: cell c holds [cell_start_[c], cell_start_[c + 1]).
  Vec3 grid_lo_{0, 0, 0}, inv_cell_{1, 1, 1};
  std::array<int, 3> cells_{1, 1, 1};
  std::vector<std::uint32_t> cell_start_;
  std::vector<std::pair<std::uint32_t, std::uint8_t>> cell_entries_;
  // Verlet candidates per particle (CSR): the triangle, its image and the particle's distance to
  // it at the build. A particle that has moved m since is at least `near - m` away (the distance
  // to a triangle changes no faster than the particle moves), so a candidate with
  // near - m - radius > hold_margin_ cannot touch and is skipped. (A centre that has passed
  // behind a face by more than the radius is not seen: the particle went through the wall.)
  struct Candidate {
    std::uint32_t tri;
    std::uint8_t image;
    double near;
  };
  std::vector<std::uint32_t> candidate_start_{0};
  std::vector<Candidate> candidates_;
  double hold_margin_ = 0;
  // Per particle at the build: the flat patch of its nearest candidate, and the nearest distance
  // of the candidates outside that patch. A particle with one contact, a face touch on that
  // patch, while the others are out of reach, needs no search (particle_forces' first branch).
  std::vector<std::uint32_t> home_patch_;
  std::vector<double> other_near_;
  // Contacts: slots [i * kMaxPerParticle, + count_[i]).
  std::vector<Slot> slots_;
  std::vector<std::uint8_t> count_;
  std::vector<Touch> touches_, kept_;                    // scratch
  std::array<std::uint8_t, kMaxPerParticle> matched_{};  // scratch
  // Per surface: the model's break separation for the last radius asked (a cube root for JKR).
  struct HoldCache {
    double radius = -1, hold = 0;
  };
  std::vector<HoldCache> hold_cache_;
  std::array<Slot, kMaxPerParticle> next_;
};

}  // namespace dem
