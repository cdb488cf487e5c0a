// ContactBook: configuration, the re-keying of the history by id, the Verlet list build and the
// exchange with DemState. The force loops are in contact_forces.cpp.
#include "contact_book.hpp"

#include <algorithm>
#include <stdexcept>
#include <string>
#include <unordered_map>

namespace dem {

void PairContacts::reserve(std::size_t count) {
  if (partner.capacity() >= count) return;
  const std::size_t want = count + count / 2 + 64;
  partner.reserve(want);
  partner_id.reserve(want);
  history.reserve(want);
  in_contact.reserve(want);
}

void PairContacts::clear_rows(std::size_t n_particles) {
  row_start.assign(n_particles + 1, 0);
  partner.clear();
  partner_id.clear();
  history.clear();
  in_contact.clear();
}

std::ptrdiff_t PairContacts::find(std::uint32_t owner, std::int64_t partner_id_wanted) const {
  if (owner + 1 >= row_start.size()) return -1;
  for (std::uint32_t q = row_start[owner]; q < row_start[owner + 1]; ++q) {
    if (partner_id[q] == partner_id_wanted) return q;
  }
  return -1;
}

void ContactBook::configure(const DemSetup& setup, const std::vector<PlaneWall>& walls, double max_radius,
                            double hold_margin, double wall_hold_margin, std::size_t n_particles) {
  hold_margin_ = hold_margin;
  wall_keeps_all_slots_.assign(walls.size(), 0);
  for (std::size_t w = 0; w < walls.size(); ++w)
    for (int a = 0; a < 3; ++a)
      if (setup.periodic[static_cast<std::size_t>(a)] && walls[w].normal[a] != 0) wall_keeps_all_slots_[w] = 1;
  wall_hold_margin_ = wall_hold_margin;
  // Skin of the Verlet list: a fifth of the largest radius (tuned with bench/bench_dem: a thicker
  // skin rebuilds less often but carries more candidates that are not in contact).
  skin_ = 0.2 * max_radius;
  grid_.configure(setup.domain_lo, setup.domain_hi, setup.periodic, 2.0 * max_radius + hold_margin_ + skin_,
                  n_particles);
  // The triangles are binned once for a reach (they do not move); again only when it grows.
  const double reach = max_radius + wall_hold_margin_ + skin_;
  if (!setup.surfaces.empty() && reach > surface_reach_) {
    surfaces_.configure(setup, reach);
    surface_reach_ = reach;
  }
  surfaces_.resize(n_particles);
  list_valid_ = false;
}

void ContactBook::forget_cached_constants() {
  for (ContactHistory& h : contacts_.history) h.zero_load_radius = 0;
  for (ContactHistory& h : wall_history_) h.zero_load_radius = 0;
  surfaces_.forget_cached_constants();
}

void ContactBook::fill_rows(std::vector<PairEntry>& pairs, const std::vector<std::int64_t>& ids) {
  const std::size_t n = ids.size();
  std::stable_sort(pairs.begin(), pairs.end(),
                   [](const PairEntry& a, const PairEntry& b) { return a.owner < b.owner; });
  contacts_.clear_rows(n);
  for (const PairEntry& e : pairs) {
    ++contacts_.row_start[e.owner + 1];
    contacts_.partner.push_back(e.partner);
    contacts_.partner_id.push_back(ids[e.partner]);
    contacts_.history.push_back(e.history);
    contacts_.in_contact.push_back(1);
  }
  for (std::size_t i = 0; i < n; ++i) contacts_.row_start[i + 1] += contacts_.row_start[i];
}

bool ContactBook::sync(const Particles& p, std::size_t nw) {
  const std::size_t n = p.size();
  if (history_ids_ == p.id) return false;
  const bool appended = history_ids_.size() <= n && std::equal(history_ids_.begin(), history_ids_.end(), p.id.begin());
  if (appended) {  // new particles without contacts yet
    contacts_.row_start.resize(n + 1, contacts_.row_start.back());
    wall_history_.resize(n * nw);
    wall_in_contact_.resize(n * nw, 0);
    surfaces_.resize(n);
    history_ids_ = p.id;
    return false;
  }
  // The caller re-ordered or replaced particles: re-key the history by id.
  std::unordered_map<std::int64_t, std::uint32_t> index;
  index.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    if (!index.emplace(p.id[i], static_cast<std::uint32_t>(i)).second) {
      throw std::invalid_argument("particle " + std::to_string(p.id[i]) + ": id is used by more than one particle");
    }
  }
  std::vector<PairEntry> entries;
  for (std::size_t r = 0; r + 1 < contacts_.row_start.size(); ++r) {
    const auto owner = index.find(history_ids_[r]);
    if (owner == index.end()) continue;
    for (std::uint32_t k = contacts_.row_start[r]; k < contacts_.row_start[r + 1]; ++k) {
      if (!contacts_.in_contact[k]) continue;  // only pairs in contact carry history
      const auto partner = index.find(contacts_.partner_id[k]);
      if (partner == index.end()) continue;
      PairEntry e{owner->second, partner->second, contacts_.history[k]};
      if (e.owner > e.partner) {  // the history is of the owner relative to the partner
        std::swap(e.owner, e.partner);
        e.history = e.history.seen_from_partner();
      }
      entries.push_back(e);
    }
  }
  fill_rows(entries, p.id);

  std::vector<ContactHistory> wall_h(n * nw);
  std::vector<std::uint8_t> wall_on(n * nw, 0);
  for (std::size_t r = 0; r < history_ids_.size() && nw > 0; ++r) {
    const auto owner = index.find(history_ids_[r]);
    if (owner == index.end()) continue;
    for (std::size_t w = 0; w < nw; ++w) {
      wall_h[owner->second * nw + w] = wall_history_[r * nw + w];
      wall_on[owner->second * nw + w] = wall_in_contact_[r * nw + w];
    }
  }
  wall_history_.swap(wall_h);
  wall_in_contact_.swap(wall_on);
  std::vector<std::int64_t> new_index(history_ids_.size(), -1);
  for (std::size_t r = 0; r < history_ids_.size(); ++r) {
    const auto it = index.find(history_ids_[r]);
    if (it != index.end()) new_index[r] = it->second;
  }
  surfaces_.remap(new_index, n);
  history_ids_ = p.id;
  return true;
}

// Builds `contacts_` from the linked cells: every pair (at least one of them free) whose gap is
// at most hold_margin + skin, in CSR order by owner, rows sorted by partner; the pairs in contact
// in the previous list keep their history and their in-contact mark.
void ContactBook::build(const ContactScene& scene, const Particles& p) {
  const std::size_t n = p.size();
  const std::vector<double>& inv_mass = scene.inv_mass;
  grid_.bin(p.position);
  found_.clear();
  const double extra = hold_margin_ + skin_;
  grid_.for_each_candidate_pair([&](std::uint32_t i, std::uint32_t j) {
    if (inv_mass[i] == 0 && inv_mass[j] == 0) return;  // two fixed particles: no effect
    const Vec3 d = scene.box.minimum_image(p.position[i] - p.position[j]);
    const double range = p.radius[i] + p.radius[j] + extra;
    if (d.squaredNorm() <= range * range) found_.emplace_back(std::min(i, j), std::max(i, j));
  });
  std::sort(found_.begin(), found_.end());
  if (found_.capacity() < found_.size() + found_.size() / 2) found_.reserve(found_.size() * 2 + 64);

  std::swap(contacts_, previous_);
  contacts_.row_start.assign(n + 1, 0);
  for (const auto& [i, j] : found_) ++contacts_.row_start[i + 1];
  for (std::size_t i = 0; i < n; ++i) contacts_.row_start[i + 1] += contacts_.row_start[i];
  const std::size_t count = found_.size();
  contacts_.reserve(count);
  contacts_.partner.resize(count);
  contacts_.partner_id.resize(count);
  contacts_.history.resize(count);
  contacts_.in_contact.resize(count);
  for (std::size_t k = 0; k < count; ++k) {  // `found_` is sorted: k is the CSR slot
    const auto [i, j] = found_[k];
    const std::int64_t partner_id = p.id[j];
    contacts_.partner[k] = j;
    contacts_.partner_id[k] = partner_id;
    const std::ptrdiff_t q = previous_.find(i, partner_id);
    const bool touching = q >= 0 && previous_.in_contact[static_cast<std::size_t>(q)];
    contacts_.in_contact[k] = touching ? 1 : 0;
    contacts_.history[k] = touching ? previous_.history[static_cast<std::size_t>(q)] : ContactHistory{};
  }
  wall_slots_.clear();
  const std::vector<PlaneWall>& walls = scene.walls;
  const std::size_t nw = walls.size();
  for (std::size_t i = 0; i < n; ++i) {
    if (inv_mass[i] == 0) continue;  // a fixed particle against a wall has no effect
    for (std::size_t w = 0; w < nw; ++w) {
      const std::size_t slot = i * nw + w;
      const double gap = (p.position[i] - walls[w].point).dot(walls[w].normal) - p.radius[i];
      if (wall_keeps_all_slots_[w] || gap <= wall_hold_margin_ + 0.5 * skin_ || wall_in_contact_[slot])
        wall_slots_.push_back(slot);
    }
  }
  surfaces_.build(p, inv_mass, wall_hold_margin_ + 0.5 * skin_, wall_hold_margin_);
  build_position_ = p.position;
  list_valid_ = true;
  ++list_builds_;
}

void ContactBook::export_to(DemState& out, std::size_t nw) const {
  const PairContacts& c = contacts_;
  for (std::size_t i = 0; i + 1 < c.row_start.size() && i < history_ids_.size(); ++i) {
    for (std::uint32_t k = c.row_start[i]; k < c.row_start[i + 1]; ++k) {
      if (c.in_contact[k]) out.pairs.push_back({history_ids_[i], c.partner_id[k], to_spring_state(c.history[k])});
    }
  }
  for (std::size_t i = 0; i < history_ids_.size() && nw > 0; ++i) {
    for (std::size_t w = 0; w < nw; ++w) {
      if (wall_in_contact_[i * nw + w]) {
        out.walls.push_back(
            {history_ids_[i], static_cast<std::uint32_t>(w), to_spring_state(wall_history_[i * nw + w])});
      }
    }
  }
  surfaces_.export_to(out, history_ids_);
}

void ContactBook::restore(std::vector<PairEntry> pairs, const std::vector<WallEntry>& walls,
                          const std::vector<DemState::SurfaceContact>& surfaces,
                          const std::vector<std::uint32_t>& surface_particle, const Particles& p, std::size_t nw) {
  const std::size_t n = p.size();
  fill_rows(pairs, p.id);
  wall_history_.assign(n * nw, ContactHistory{});
  wall_in_contact_.assign(n * nw, 0);
  for (const WallEntry& w : walls) {
    const std::size_t slot = w.particle * nw + w.wall;
    wall_history_[slot] = w.history;
    wall_in_contact_[slot] = 1;
  }
  surfaces_.restore(surfaces, surface_particle, n);
  history_ids_ = p.id;
  totals_.pair_contacts = pairs.size();
  totals_.wall_contacts = walls.size() + surfaces.size();
}

std::vector<std::pair<std::int64_t, std::int64_t>> ContactBook::contact_pairs() const {
  const PairContacts& c = contacts_;
  std::vector<std::pair<std::int64_t, std::int64_t>> pairs;
  for (std::size_t i = 0; i + 1 < c.row_start.size(); ++i) {
    for (std::uint32_t k = c.row_start[i]; k < c.row_start[i + 1]; ++k) {
      if (!c.in_contact[k]) continue;
      pairs.emplace_back(std::min(history_ids_[i], c.partner_id[k]), std::max(history_ids_[i], c.partner_id[k]));
    }
  }
  std::sort(pairs.begin(), pairs.end());
  return pairs;
}

std::vector<std::int64_t> ContactBook::wall_contact_ids() const {
  const std::size_t n = history_ids_.size();
  const std::size_t nw = n > 0 ? wall_in_contact_.size() / n : 0;
  std::vector<std::int64_t> ids;
  for (std::size_t i = 0; i < n; ++i) {
    bool touching = surfaces_.touching(i);
    for (std::size_t w = 0; w < nw && !touching; ++w) touching = wall_in_contact_[i * nw + w] != 0;
    if (touching) ids.push_back(history_ids_[i]);
  }
  std::sort(ids.begin(), ids.end());
  return ids;
}

}  // namespace dem
