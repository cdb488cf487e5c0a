// SurfaceContacts: the triangle table and its grid, the candidate search and the contacts of
// particles with triangulated walls (surface_contacts.hpp).
#include "surface_contacts.hpp"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <variant>

namespace dem {
namespace {

// Cone tests and the merge of equal touches allow for rounding: a touch is dropped only where
// the neighbouring feature is nearer by more than this (relative) amount, and two touches whose
// normals and distances agree to it are one.
constexpr double kConeSlack = 1e-12;
constexpr double kSameNormal = 1e-10;

// The cell of a coordinate in cell units, clamped into [0, n) (NaN: 0).
int cell_index(double v, int n) {
  if (!(v > 0)) return 0;
  if (!(v < n)) return n - 1;
  return static_cast<int>(v);
}

int edge_of(geom::Feature f) { return static_cast<int>(f) - static_cast<int>(geom::Feature::kEdgeAB); }
int vertex_of(geom::Feature f) { return static_cast<int>(f) - static_cast<int>(geom::Feature::kVertexA); }

}  // namespace

void SurfaceContacts::configure(const DemSetup& setup, double reach) {
  triangles_.clear();
  for (std::size_t s = 0; s < setup.surfaces.size(); ++s) {
    const geom::Surface& surface = setup.surfaces[s];
    for (const geom::Triangle& t : surface.triangles) {
      Tri tri;
      for (int k = 0; k < 3; ++k) tri.corner[k] = surface.vertices[t[k]];
      tri.normal = (tri.corner[1] - tri.corner[0]).cross(tri.corner[2] - tri.corner[0]).normalized();
      for (int k = 0; k < 3; ++k) tri.into[k] = tri.normal.cross(tri.corner[(k + 1) % 3] - tri.corner[k]).normalized();
      tri.surface = static_cast<std::uint32_t>(s);
      triangles_.push_back(tri);
    }
  }
  image_shift_.assign(1, Vec3::Zero());
  const Vec3 length = setup.domain_hi - setup.domain_lo;
  periodic_ = setup.periodic;
  period_ = length;
  for (int a = 0; a < 3; ++a) {
    if (!setup.periodic[a]) continue;
    const std::size_t n = image_shift_.size();
    for (std::size_t k = 0; k < n; ++k) {
      for (const double sign : {-1.0, 1.0}) {
        Vec3 s = image_shift_[k];
        s[a] += sign * length[a];
        image_shift_.push_back(s);
      }
    }
  }
  build_adjacency(setup);
  find_patches();
  bin_triangles(setup, reach);
  hold_cache_.assign(setup.surfaces.size(), HoldCache{});
}

// Topological vertices: corners equal to 1e-10 of the box, with a coordinate on the upper face
// of a periodic axis taken as on the lower face (the same point of the periodic box).
void SurfaceContacts::build_adjacency(const DemSetup& setup) {
  const Vec3 length = setup.domain_hi - setup.domain_lo;
  const double quantum = 1e-10 * length.norm();
  std::map<std::array<long long, 4>, std::uint32_t> ids;
  auto vertex_id = [&](const Vec3& v, std::uint32_t surface) {
    std::array<long long, 4> key{0, 0, 0, surface};
    for (int a = 0; a < 3; ++a) {
      double x = v[a];
      if (setup.periodic[a] && std::abs(x - setup.domain_hi[a]) <= quantum) x = setup.domain_lo[a];
      key[a] = std::llround((x - setup.domain_lo[a]) / quantum);
    }
    return ids.emplace(key, static_cast<std::uint32_t>(ids.size())).first->second;
  };
  for (Tri& t : triangles_)
    for (int k = 0; k < 3; ++k) t.vertex[k] = vertex_id(t.corner[k], t.surface);
  std::map<std::pair<std::uint32_t, std::uint32_t>, std::vector<std::uint32_t>> edges;
  for (std::uint32_t i = 0; i < triangles_.size(); ++i) {
    for (int k = 0; k < 3; ++k) {
      const std::uint32_t u = triangles_[i].vertex[k], w = triangles_[i].vertex[(k + 1) % 3];
      edges[{std::min(u, w), std::max(u, w)}].push_back(i);
    }
  }
  for (std::uint32_t i = 0; i < triangles_.size(); ++i) {
    for (int k = 0; k < 3; ++k) {
      const std::uint32_t u = triangles_[i].vertex[k], w = triangles_[i].vertex[(k + 1) % 3];
      const auto& sharing = edges[{std::min(u, w), std::max(u, w)}];
      triangles_[i].neighbour[k] = -1;
      for (const std::uint32_t j : sharing)
        if (j != i) {
          triangles_[i].neighbour[k] = static_cast<std::int32_t>(j);
          break;
        }
    }
  }
  vertex_start_.assign(ids.size() + 1, 0);
  for (const Tri& t : triangles_)
    for (const std::uint32_t v : t.vertex) ++vertex_start_[v + 1];
  for (std::size_t v = 0; v < ids.size(); ++v) vertex_start_[v + 1] += vertex_start_[v];
  vertex_tris_.assign(vertex_start_.back(), 0);
  std::vector<std::uint32_t> fill(vertex_start_.begin(), vertex_start_.end() - 1);
  for (std::uint32_t i = 0; i < triangles_.size(); ++i)
    for (const std::uint32_t v : triangles_[i].vertex) vertex_tris_[fill[v]++] = i;
}

// Flat patches: breadth-first over the neighbours across edges that lie in the triangle's plane
// (normals equal to 1e-12, the neighbour's far corner off the plane by at most 1e-12 of the
// shared edge's length; measured in the neighbour's own corners, so across a periodic seam too).
void SurfaceContacts::find_patches() {
  constexpr std::uint32_t kUnset = 0xffffffffu;
  for (Tri& t : triangles_) t.patch = kUnset;
  std::uint32_t next = 0;
  std::vector<std::uint32_t> queue;
  for (std::uint32_t seed = 0; seed < triangles_.size(); ++seed) {
    if (triangles_[seed].patch != kUnset) continue;
    triangles_[seed].patch = next;
    queue.assign(1, seed);
    for (std::size_t head = 0; head < queue.size(); ++head) {
      const Tri& t = triangles_[queue[head]];
      for (int k = 0; k < 3; ++k) {
        const std::int32_t nb = t.neighbour[k];
        if (nb < 0 || triangles_[nb].patch != kUnset) continue;
        Tri& o = triangles_[nb];
        if (!(o.normal.dot(t.normal) > 1 - 1e-12)) continue;
        double off = 0, edge = 0;
        for (int j = 0; j < 3; ++j) {
          off = std::max(off, std::abs((o.corner[(j + 1) % 3] - o.corner[j]).dot(t.normal)));
          edge = std::max(edge, (o.corner[(j + 1) % 3] - o.corner[j]).norm());
        }
        if (off > 1e-12 * edge) continue;
        o.patch = next;
        queue.push_back(static_cast<std::uint32_t>(nb));
      }
    }
    ++next;
  }
}

// Each (triangle, image) goes into every cell that its bounding box, grown by `reach`, overlaps
// (a counting sort in two passes). The cells are at least `reach` wide, and grown until there are
// at most max(4096, 32 triangles) of them: a few big triangles in a big box get a small grid.
void SurfaceContacts::bin_triangles(const DemSetup& setup, double reach) {
  const Vec3 length = setup.domain_hi - setup.domain_lo;
  double cell = std::max(reach, 1e-300);
  auto count_cells = [&](double c) {
    double total = 1;
    for (int a = 0; a < 3; ++a) total *= std::max(1.0, std::floor(length[a] / c));
    return total;
  };
  const double most = std::max(4096.0, 32.0 * double(triangles_.size()));
  while (count_cells(cell) > most) cell *= 1.5;
  for (int a = 0; a < 3; ++a) {
    cells_[a] = static_cast<int>(std::max(1.0, std::floor(length[a] / cell)));
    inv_cell_[a] = cells_[a] / length[a];
  }
  grid_lo_ = setup.domain_lo;
  const std::size_t n_cells = std::size_t(cells_[0]) * cells_[1] * cells_[2];
  // Calls visit(cell, triangle, image) for every entry.
  auto for_each_entry = [&](auto&& visit) {
    for (std::uint32_t t = 0; t < triangles_.size(); ++t) {
      const Tri& tri = triangles_[t];
      const Vec3 lo = tri.corner[0].cwiseMin(tri.corner[1]).cwiseMin(tri.corner[2]).array() - reach;
      const Vec3 hi = tri.corner[0].cwiseMax(tri.corner[1]).cwiseMax(tri.corner[2]).array() + reach;
      for (std::size_t img = 0; img < image_shift_.size(); ++img) {
        std::array<int, 3> c0, c1;
        bool inside = true;
        for (int a = 0; a < 3; ++a) {
          const double l = (lo[a] + image_shift_[img][a] - grid_lo_[a]) * inv_cell_[a];
          const double h = (hi[a] + image_shift_[img][a] - grid_lo_[a]) * inv_cell_[a];
          if (!(h >= 0 && l < cells_[a])) inside = false;
          c0[a] = cell_index(l, cells_[a]);
          c1[a] = cell_index(h, cells_[a]);
        }
        if (!inside) continue;
        for (int z = c0[2]; z <= c1[2]; ++z)
          for (int y = c0[1]; y <= c1[1]; ++y)
            for (int x = c0[0]; x <= c1[0]; ++x)
              visit((std::size_t(z) * cells_[1] + y) * cells_[0] + x, t, static_cast<std::uint8_t>(img));
      }
    }
  };
  cell_start_.assign(n_cells + 1, 0);
  for_each_entry([&](std::size_t c, std::uint32_t, std::uint8_t) { ++cell_start_[c + 1]; });
  for (std::size_t c = 0; c < n_cells; ++c) cell_start_[c + 1] += cell_start_[c];
  cell_entries_.assign(cell_start_.back(), {0, 0});
  std::vector<std::uint32_t> fill(cell_start_.begin(), cell_start_.end() - 1);
  for_each_entry([&](std::size_t c, std::uint32_t t, std::uint8_t img) { cell_entries_[fill[c]++] = {t, img}; });
}

void SurfaceContacts::build(const Particles& p, const std::vector<double>& inv_mass, double reach_extra,
                            double hold_margin) {
  hold_margin_ = hold_margin;
  const std::size_t n = p.size();
  candidate_start_.assign(n + 1, 0);
  candidates_.clear();
  if (triangles_.empty()) return;
  build_x_ = p.position;
  home_patch_.assign(n, kNone);
  other_near_.assign(n, 0.0);
  for (std::size_t i = 0; i < n; ++i) {
    candidate_start_[i + 1] = candidate_start_[i];
    if (inv_mass[i] == 0) continue;  // a fixed particle against a wall has no effect
    const Vec3& x = p.position[i];
    std::size_t cell = 0;
    for (int a = 2; a >= 0; --a) {
      const int c = cell_index((x[a] - grid_lo_[a]) * inv_cell_[a], cells_[a]);
      cell = cell * cells_[a] + c;
    }
    const double range = p.radius[i] + reach_extra;
    for (std::uint32_t e = cell_start_[cell]; e < cell_start_[cell + 1]; ++e) {
      const auto [t, img] = cell_entries_[e];
      const Tri& tri = triangles_[t];
      const Vec3 xs = x - image_shift_[img];
      const Vec3 q = geom::closest_point_on_triangle(xs, tri.corner[0], tri.corner[1], tri.corner[2]).point;
      const double d2 = (xs - q).squaredNorm();
      if (d2 <= range * range) {
        candidates_.push_back({t, img, std::sqrt(d2)});
        ++candidate_start_[i + 1];
      }
    }
    // In (triangle, image) order: the touches, and so the contacts, come in an order that does
    // not depend on the cell the particle was in at the build (a resumed run gives the same bits).
    std::sort(candidates_.begin() + candidate_start_[i], candidates_.end(), [](const Candidate& a, const Candidate& b) {
      return a.tri != b.tri ? a.tri < b.tri : a.image < b.image;
    });
    home(i);
  }
}

// home_patch_ and other_near_ of particle i (its candidates built), and the images of its
// contacts' face triangles among them (a face triangle no longer a candidate is forgotten).
void SurfaceContacts::home(std::size_t i) {
  const std::uint32_t begin = candidate_start_[i], end = candidate_start_[i + 1];
  double nearest = std::numeric_limits<double>::infinity(), other = nearest;
  for (std::uint32_t e = begin; e < end; ++e)
    if (candidates_[e].near < nearest)
      nearest = candidates_[e].near, home_patch_[i] = triangles_[candidates_[e].tri].patch;
  for (std::uint32_t e = begin; e < end; ++e)
    if (triangles_[candidates_[e].tri].patch != home_patch_[i]) other = std::min(other, candidates_[e].near);
  other_near_[i] = other;
  for (std::size_t k = 0; k < count_[i]; ++k) {
    Slot& slot = slots_[i * kMaxPerParticle + k];
    if (slot.face == kNone) continue;
    std::uint32_t e = begin;
    while (e < end && candidates_[e].tri != slot.face) ++e;
    if (e < end) {
      slot.face_image = candidates_[e].image;
    } else {
      slot.face = kNone;
    }
  }
}

// The touch is a local minimum of the distance over its surface (not over a nearer
// neighbouring feature) and the first report of its feature.
bool SurfaceContacts::keeps(const Touch& t, const std::vector<Touch>& all) const {
  const Tri& tri = triangles_[t.tri];
  if (t.feature == geom::Feature::kFace) return true;
  if (geom::is_edge(t.feature)) {
    const int k = edge_of(t.feature);
    const std::int32_t nb = tri.neighbour[k];
    if (nb < 0) return true;  // an open edge of the surface
    const Tri& other = triangles_[nb];
    const std::uint32_t u = tri.vertex[k], w = tri.vertex[(k + 1) % 3];
    for (int j = 0; j < 3; ++j) {
      const std::uint32_t a = other.vertex[j], b = other.vertex[(j + 1) % 3];
      if ((a == u && b == w) || (a == w && b == u)) {
        if (t.normal.dot(other.into[j]) > kConeSlack) return false;  // over the neighbour's face
      }
    }
    for (const Touch& o : all) {
      if (o.tri != static_cast<std::uint32_t>(nb)) continue;
      if (o.feature == geom::Feature::kFace) return false;
      if (geom::is_edge(o.feature) && o.tri < t.tri) {
        const int j = edge_of(o.feature);
        const std::uint32_t a = other.vertex[j], b = other.vertex[(j + 1) % 3];
        if ((a == u && b == w) || (a == w && b == u)) return false;  // the same edge, reported first there
      }
    }
    return true;
  }
  const std::uint32_t v = tri.vertex[vertex_of(t.feature)];
  for (std::uint32_t q = vertex_start_[v]; q < vertex_start_[v + 1]; ++q) {
    const Tri& f = triangles_[vertex_tris_[q]];
    for (int j = 0; j < 3; ++j) {
      if (f.vertex[j] != v) continue;
      const double len = (f.corner[(j + 1) % 3] - f.corner[j]).norm() + (f.corner[(j + 2) % 3] - f.corner[j]).norm();
      if (t.normal.dot(f.corner[(j + 1) % 3] - f.corner[j]) > kConeSlack * len ||
          t.normal.dot(f.corner[(j + 2) % 3] - f.corner[j]) > kConeSlack * len)
        return false;  // an incident edge comes nearer
    }
  }
  for (const Touch& o : all) {
    if (&o == &t) continue;
    const Tri& f = triangles_[o.tri];
    const bool incident = f.vertex[0] == v || f.vertex[1] == v || f.vertex[2] == v;
    if (!incident) continue;
    if (!geom::is_vertex(o.feature)) return false;
    if (f.vertex[vertex_of(o.feature)] == v && o.tri < t.tri) return false;
  }
  return true;
}

template <class Model>
void SurfaceContacts::particle_forces(const Model& model, const std::vector<double>& surface_energy,
                                      const Vec3& predicted, Particles& p, std::size_t i, double history_dt,
                                      double& elastic_energy, double& max_overlap_ratio, std::size_t& contacts) {
  const double r = p.radius[i];
  Vec3 x = p.position[i];
  for (int a = 0; a < 3; ++a) {  // back to the image the candidates were found for
    if (!periodic_[a]) continue;
    const double d = x[a] - build_x_[i][a];
    if (d > 0.5 * period_[a]) {
      x[a] -= period_[a];
    } else if (d < -0.5 * period_[a]) {
      x[a] += period_[a];
    }
  }
  Slot* const mine = &slots_[i * kMaxPerParticle];
  const std::size_t had = count_[i];
  auto held_on = [&](std::uint32_t surface) {
    for (std::size_t k = 0; k < had; ++k)
      if (mine[k].surface == surface) return true;
    return false;
  };
  const double moved2 = (x - build_x_[i]).squaredNorm();
  // The load of contact `t` with springs `history`, added to the particle's.
  auto apply = [&](const Touch& t, ContactHistory& history) __attribute__((always_inline)) {
    ContactKinematics c;
    c.normal = t.normal;
    c.overlap = r - t.distance;
    c.relative_velocity = p.velocity[i] - r * p.angular_velocity[i].cross(t.normal);
    c.normal_velocity = predicted.dot(t.normal);
    c.reduced_mass = p.mass[i];
    c.twist_rate = 0.5 * p.angular_velocity[i].dot(t.normal);
    c.effective_radius = r;
    c.relative_angular_velocity = p.angular_velocity[i];
    c.surface_energy = surface_energy[triangles_[t.tri].surface];
    const ContactLoad load = model(c, history_dt, history);
    p.contact_force[i] += load.normal_force + load.tangential_force;
    p.contact_torque[i] -= r * t.normal.cross(load.tangential_force);
    if constexpr (Model::kResistsRollingAndTwisting) p.contact_torque[i] += load.resistance_torque;
    ++contacts;
    elastic_energy += load.elastic_energy;
    max_overlap_ratio = std::max(max_overlap_ratio, c.overlap / r);
  };
  // One contact, at the projection onto a triangle of the home patch at the last evaluation,
  // every other patch out of reach: if the projection still falls on that triangle, its plane's
  // contact is the only one (the rest of the patch is farther, home_patch_); if that is no
  // touch, there is none.
  const double margin = other_near_[i] - r - hold_margin_;  // how far it may move from the build
  if (had == 1 && mine[0].face != kNone && margin > 0 && margin * margin > moved2 &&
      triangles_[mine[0].face].patch == home_patch_[i]) {
    const Tri& tri = triangles_[mine[0].face];
    const Vec3 xs = x - image_shift_[mine[0].face_image];
    // The projection onto the plane lies in the triangle: the patch's contact is the plane's,
    // with the numbers the general search below gives it (over_face), so that which of the two
    // runs (it depends on when the Verlet list was built) changes no bit.
    if (over_face(tri, xs)) {
      const double h = (xs - tri.corner[0]).dot(tri.normal);
      const Touch t{mine[0].face, geom::Feature::kFace, tri.normal, h, mine[0].face_image};
      const double gap = t.distance - r;
      bool touching = gap < 0;
      if (!touching && gap <= hold_margin_) {  // held up to the model's break separation
        HoldCache& hc = hold_cache_[tri.surface];
        if (hc.radius != r) hc = {r, model.break_separation(r, surface_energy[tri.surface])};
        touching = hc.hold > 0 && gap <= hc.hold;
      }
      if (!touching) {
        count_[i] = 0;  // the contact ends: its springs are dropped
        return;
      }
      mine[0].normal = t.normal;
      apply(t, mine[0].history);
      return;
    }
  }
  // The last evaluation's face triangles and their flat patches. While such a triangle gives a
  // face touch again (most often), the other triangles of its patch are not evaluated
  // (Tri::patch); when one does not, the search is made again without skipping.
  std::array<std::uint32_t, kMaxPerParticle> face_tri, face_patch;
  std::size_t faces = 0;
  for (std::size_t k = 0; k < had; ++k)
    if (mine[k].face != kNone) {
      face_tri[faces] = mine[k].face;
      face_patch[faces++] = triangles_[mine[k].face].patch;
    }
  const double reach = r + hold_margin_ + std::sqrt(moved2);
  const std::uint32_t begin = candidate_start_[i], end = candidate_start_[i + 1];
  for (int attempt = 0; attempt < 2; ++attempt) {
    touches_.clear();
    std::size_t faces_again = 0;
    for (std::uint32_t e = begin; e < end; ++e) {
      const Candidate& cand = candidates_[e];
      if (cand.near > reach) continue;  // cannot touch yet (see Candidate)
      const std::uint32_t t = cand.tri, img = cand.image;
      const Tri& tri = triangles_[t];
      bool remembered = false, skip = false;
      for (std::size_t k = 0; k < faces; ++k) {
        remembered = remembered || face_tri[k] == t;
        skip = skip || (face_patch[k] == tri.patch && face_tri[k] != t);
      }
      if (skip) continue;
      const Vec3 xs = x - image_shift_[img];
      Touch touch{t, geom::Feature::kFace, tri.normal, 0.0, static_cast<std::uint8_t>(img)};
      if (over_face(tri, xs)) {
        touch.distance = (xs - tri.corner[0]).dot(tri.normal);  // signed: as for a plane wall
      } else {
        const geom::ClosestPoint cp = geom::closest_point_on_triangle(xs, tri.corner[0], tri.corner[1], tri.corner[2]);
        touch.feature = cp.feature;
        if (cp.feature == geom::Feature::kFace) {
          touch.distance = (xs - tri.corner[0]).dot(tri.normal);
        } else {
          const Vec3 d = xs - cp.point;
          touch.distance = d.norm();
          if (touch.distance > 0) touch.normal = d / touch.distance;
        }
      }
      const double gap = touch.distance - r;
      bool touching = gap < 0;
      if (!touching && gap <= hold_margin_ && held_on(tri.surface)) {  // a formed contact holds up to
        HoldCache& h = hold_cache_[tri.surface];                       // the model's break separation
        if (h.radius != r) h = {r, model.break_separation(r, surface_energy[tri.surface])};
        touching = h.hold > 0 && gap <= h.hold;
      }
      if (!touching) continue;
      touches_.push_back(touch);
      if (remembered && touch.feature == geom::Feature::kFace) ++faces_again;
    }
    if (faces_again == faces) break;
    faces = 0;  // a remembered face is gone: evaluate every candidate
  }
  kept_.clear();
  for (const Touch& t : touches_) {
    if (!keeps(t, touches_)) continue;
    bool same = false;  // one contact reported through two features (to rounding)
    for (const Touch& k : kept_)
      same = same || (triangles_[k.tri].surface == triangles_[t.tri].surface &&
                      k.normal.dot(t.normal) > 1 - kSameNormal && std::abs(k.distance - t.distance) <= kSameNormal * r);
    if (!same && kept_.size() < kMaxPerParticle) kept_.push_back(t);
  }
  // Springs: each contact takes those of the previous contact on its surface with the nearest
  // normal (within 60 degrees); the others start unstretched.
  matched_.fill(0);
  std::size_t now = 0;
  for (const Touch& t : kept_) {
    const std::uint32_t surface = triangles_[t.tri].surface;
    int best = -1;
    double best_dot = 0.5;
    for (std::size_t k = 0; k < had; ++k) {
      if (matched_[k] || mine[k].surface != surface) continue;
      const double d = mine[k].normal.dot(t.normal);
      if (d > best_dot) best_dot = d, best = static_cast<int>(k);
    }
    Slot& slot = next_[now++];
    slot.surface = surface;
    slot.normal = t.normal;
    // A touch at the projection onto its triangle's plane (a face touch, or an edge or vertex one
    // on the rim, to rounding) can take the first branch next time.
    slot.face = t.feature == geom::Feature::kFace || t.normal.dot(triangles_[t.tri].normal) > 1 - 1e-12 ? t.tri : kNone;
    slot.face_image = t.image;
    slot.history = best >= 0 ? mine[best].history : ContactHistory{};
    if (best >= 0) matched_[best] = 1;
    apply(t, slot.history);
  }
  for (std::size_t k = 0; k < now; ++k) mine[k] = next_[k];
  count_[i] = static_cast<std::uint8_t>(now);
}

void SurfaceContacts::evaluate(const ContactModel& model, const std::vector<double>& surface_energy,
                               const std::vector<Vec3>& predicted_velocity, Particles& p, double history_dt,
                               double& elastic_energy, double& max_overlap_ratio, std::size_t& contacts) {
  if (triangles_.empty()) return;
  std::visit(
      [&](const auto& m) {
        for (std::size_t i = 0; i + 1 < candidate_start_.size(); ++i) {
          if (candidate_start_[i] == candidate_start_[i + 1] && count_[i] == 0) continue;
          particle_forces(m, surface_energy, predicted_velocity[i], p, i, history_dt, elastic_energy, max_overlap_ratio,
                          contacts);
        }
      },
      model);
}

void SurfaceContacts::resize(std::size_t n) {
  slots_.resize(n * kMaxPerParticle);
  count_.resize(n, 0);
}

void SurfaceContacts::remap(const std::vector<std::int64_t>& new_index, std::size_t n) {
  std::vector<Slot> slots(n * kMaxPerParticle);
  std::vector<std::uint8_t> count(n, 0);
  for (std::size_t old = 0; old < new_index.size() && old < count_.size(); ++old) {
    if (new_index[old] < 0) continue;
    const std::size_t i = static_cast<std::size_t>(new_index[old]);
    count[i] = count_[old];
    std::copy_n(&slots_[old * kMaxPerParticle], count_[old], &slots[i * kMaxPerParticle]);
  }
  slots_.swap(slots);
  count_.swap(count);
  candidate_start_.assign(n + 1, 0);  // rebuilt with the list
  candidates_.clear();
}

void SurfaceContacts::forget_cached_constants() {
  for (Slot& s : slots_) s.history.zero_load_radius = 0;
}

void SurfaceContacts::export_to(DemState& out, const std::vector<std::int64_t>& ids) const {
  for (std::size_t i = 0; i < count_.size() && i < ids.size(); ++i)
    for (std::size_t k = 0; k < count_[i]; ++k) {
      const Slot& s = slots_[i * kMaxPerParticle + k];
      out.surface_contacts.push_back({ids[i], s.surface, s.normal, to_spring_state(s.history)});
    }
}

void SurfaceContacts::restore(const std::vector<DemState::SurfaceContact>& contacts,
                              const std::vector<std::uint32_t>& particle, std::size_t n) {
  slots_.assign(n * kMaxPerParticle, Slot{});
  count_.assign(n, 0);
  for (std::size_t k = 0; k < contacts.size(); ++k) {
    const std::uint32_t i = particle[k];
    if (count_[i] >= kMaxPerParticle) continue;  // checked by DemSystem::restore
    Slot& s = slots_[i * kMaxPerParticle + count_[i]++];
    s.surface = contacts[k].surface;
    s.normal = contacts[k].normal;
    s.history = from_spring_state(contacts[k].spring);
  }
  candidate_start_.assign(n + 1, 0);
  candidates_.clear();
}

}  // namespace dem
