// The force loops of ContactBook: particle pairs of the Verlet list and (particle, wall) slots.
// They are templates over the contact model, dispatched once per evaluation through std::variant,
// so the per-contact call is static and inlined.
#include <algorithm>
#include <cmath>
#include <variant>

#include "contact_book.hpp"

namespace dem {

template <class Model>
void ContactBook::pair_forces(const Model& model, const ContactScene& scene, Particles& p, double history_dt) {
  const std::size_t n = p.size();
  const std::vector<double>& inv_mass = scene.inv_mass;
  const std::vector<Vec3>& predicted_velocity = scene.predicted_velocity;
  PairContacts& contacts = contacts_;
  totals_.pair_contacts = 0;
  for (std::uint32_t i = 0; i < n; ++i) {
    const double ri = p.radius[i];
    const Vec3 xi = p.position[i];
    for (std::uint32_t k = contacts.row_start[i]; k < contacts.row_start[i + 1]; ++k) {
      const std::uint32_t j = contacts.partner[k];
      const double rj = p.radius[j];
      const Vec3 d = scene.box.minimum_image(xi - p.position[j]);
      const double reach = ri + rj;
      const double dist2 = d.squaredNorm();
      // In contact when the spheres overlap, or, for a contact formed earlier, while the gap is
      // at most the model's break_separation (adhesive models: delta >= -delta_C).
      if (!(dist2 < reach * reach)) {
        bool holds = false;
        if (contacts.in_contact[k] && hold_margin_ > 0 && dist2 <= (reach + hold_margin_) * (reach + hold_margin_)) {
          const double gap = std::sqrt(dist2) - reach;
          holds = gap <= model.break_separation(ri * rj / reach, scene.pair_surface_energy);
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
      ++totals_.pair_contacts;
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
      c.surface_energy = scene.pair_surface_energy;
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
      totals_.elastic_energy += load.elastic_energy;
      totals_.max_overlap_ratio = std::max(totals_.max_overlap_ratio, c.overlap / std::min(ri, rj));
    }
  }
}

template <class Model>
void ContactBook::wall_forces(const Model& model, const ContactScene& scene, Particles& p, double history_dt) {
  const std::vector<PlaneWall>& walls = scene.walls;
  const std::size_t nw = walls.size();
  for (const std::size_t slot : wall_slots_) {  // (particle, wall) in the order i, w
    const std::size_t i = slot / nw, w = slot % nw;
    const double r = p.radius[i];
    const Vec3& normal = walls[w].normal;  // from the wall towards the particle
    const double overlap = r - (p.position[i] - walls[w].point).dot(normal);
    const double gamma = scene.wall_surface_energy[w];
    // In contact when overlapping, or, once formed, while the gap is within the model's
    // break_separation (adhesive walls: delta >= -delta_C).
    const double hold = wall_in_contact_[slot] ? model.break_separation(r, gamma) : 0.0;
    if (!(overlap > 0) && !(hold > 0 && -overlap <= hold)) {
      // History dropped when the contact ends (a slot out of contact holds the default history:
      // nothing else writes it).
      if (wall_in_contact_[slot]) {
        wall_in_contact_[slot] = 0;
        wall_history_[slot] = ContactHistory{};
      }
      continue;
    }
    ContactKinematics c;
    c.normal = normal;
    c.overlap = overlap;
    c.relative_velocity = p.velocity[i] - r * p.angular_velocity[i].cross(normal);
    c.normal_velocity = scene.predicted_velocity[i].dot(normal);
    c.reduced_mass = p.mass[i];
    c.twist_rate = 0.5 * p.angular_velocity[i].dot(normal);
    c.effective_radius = r;
    c.relative_angular_velocity = p.angular_velocity[i];
    c.surface_energy = gamma;
    const ContactLoad load = model(c, history_dt, wall_history_[slot]);
    p.contact_force[i] += load.normal_force + load.tangential_force;
    p.contact_torque[i] -= r * normal.cross(load.tangential_force);
    if constexpr (Model::kResistsRollingAndTwisting) {
      p.contact_torque[i] += load.resistance_torque;
    }
    wall_in_contact_[slot] = 1;
    ++totals_.wall_contacts;
    totals_.elastic_energy += load.elastic_energy;
    totals_.max_overlap_ratio = std::max(totals_.max_overlap_ratio, overlap / r);
  }
}

void ContactBook::evaluate(const ContactScene& scene, Particles& p, double history_dt) {
  std::fill(p.contact_force.begin(), p.contact_force.end(), Vec3::Zero());
  std::fill(p.contact_torque.begin(), p.contact_torque.end(), Vec3::Zero());
  totals_.elastic_energy = 0;
  totals_.max_overlap_ratio = 0;
  totals_.wall_contacts = 0;
  std::visit(
      [&](const auto& model) {
        if (!list_valid_) build(scene, p);
        pair_forces(model, scene, p, history_dt);
        wall_forces(model, scene, p, history_dt);
      },
      scene.model);
  surfaces_.evaluate(scene.model, scene.surface_energy, scene.predicted_velocity, p, history_dt, totals_.elastic_energy,
                     totals_.max_overlap_ratio, totals_.wall_contacts);
}

}  // namespace dem
