// What every contact model file shares: the kinematics the force loop hands to a model, the load
// it returns, the contact history it keeps and the frame rotation of history springs.
//
// A contact model is a plain value type (validated numbers only) with
//   static constexpr std::string_view kName;     // its name (kContactModelNames)
//   static constexpr bool kAdhesive;             // honours surface energies
//   static constexpr bool kResistsRollingAndTwisting;  // returns ContactLoad::resistance_torque
//   static std::optional<DerivedProblem> params_problem(const ContactParams&);
//   static Model from_params(const ContactParams&);    // validates, throws std::invalid_argument
//   ContactTime contact_time(const ContactCase&) const;
//   std::optional<DerivedProblem> range_problem(const ContactCase&) const;
//   double break_separation(double effective_radius, double surface_energy) const;
//   ContactLoad operator()(const ContactKinematics&, double dt, ContactHistory&) const;
// `params_problem` checks the parameters kContactParams gives the model (contact_range_problem,
// dem/contact_params.hpp) and the constants the model derives from them; `from_params` throws
// what it finds. `contact_time` is the duration of a binary collision of the case, which limits
// the DEM step; `range_problem` the first quantity of such a contact that is not finite
// (ContactLaw, dem/contact_params.hpp, calls both).
// `break_separation` is how far apart (a positive gap, [m]) a formed contact holds before it
// breaks: 0 for non-adhesive models, delta_C for JKR (Marshall's rule).
//
// Units: SI (m, kg, s, N, N m, Pa, J/m^2).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>  // cross products

#include <cmath>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>

#include "dem/contact_params.hpp"

namespace dem {

// A number as the models' messages print it (6 significant digits).
inline std::string format_number(double v) {
  std::ostringstream out;
  out.precision(6);
  out << v;
  return out.str();
}

// What from_params throws for a problem of params_problem: "contact.NAME WHAT".
inline void throw_if(const std::optional<DerivedProblem>& problem) {
  if (problem) throw std::invalid_argument("contact." + problem->field + " " + problem->what);
}

// Kinematics of one contact as the force loop hands it to a contact model.
struct ContactKinematics {
  Eigen::Vector3d normal;                     // unit, from the partner (or wall) towards this particle
  double overlap;                             // [m]; > 0 when touching, < 0 for a JKR contact in tension
  Eigen::Vector3d relative_velocity;          // contact-point velocity of this particle minus partner's,
                                              // at the half step v(n+1/2) [m/s]
  double normal_velocity;                     // relative normal velocity predicted at the full step,
                                              // (v_i - v_j)(n) + dt a(n), along normal [m/s]
  double reduced_mass;                        // m* [kg]; m for a wall or fixed partner
  double twist_rate;                          // mean spin of the two bodies about normal [rad/s]: the
                                              // contact frame turns with it (a wall does not spin)
  double effective_radius;                    // R* = R_i R_j / (R_i + R_j), R for a wall [m]
  Eigen::Vector3d relative_angular_velocity;  // omega_i - omega_j (omega_i for a wall), half step
                                              // [rad/s]
  double surface_energy;                      // gamma of the two surfaces [J/m^2]; 0 = non-adhesive
};

// Load on this particle (the partner gets the opposite), tangential part separate for torques.
struct ContactLoad {
  Eigen::Vector3d normal_force;
  Eigen::Vector3d tangential_force;  // acts at the contact point (torque -r n x F_t)
  double elastic_energy;             // energy stored in the springs of this contact [J]
  // Rolling plus twisting resistance torque on this particle [N m]; the partner gets the
  // opposite. Read only from models with kResistsRollingAndTwisting.
  Eigen::Vector3d resistance_torque = Eigen::Vector3d::Zero();
};

// State a contact carries from one sub-step to the next, keyed by the ids of the pair (or particle
// id and wall index). A new contact starts from the default (unstretched springs).
struct ContactHistory {
  // Sliding spring xi_s [m] of this particle relative to the partner: it changes sign when the
  // pair is seen from the partner.
  Eigen::Vector3d tangential_displacement = Eigen::Vector3d::Zero();
  // Rolling spring xi_R [m], integral of v_R = -R* (omega_i - omega_j) x n, and twist angle
  // theta_t [rad], integral of (omega_i - omega_j) . n: both are the same seen from either
  // particle (the swap of i and j also flips n).
  Eigen::Vector3d rolling_displacement = Eigen::Vector3d::Zero();
  double twist_angle = 0;
  // JKR: sqrt(a / a0) at the last evaluation, the warm start of the contact-radius solve; 0 for
  // a contact that has not been evaluated yet.
  double contact_radius_root = 0;
  // JKR: a0 of this contact [m], a cube root computed once when the contact is first evaluated
  // (0: not yet); DemSystem clears it whenever the caller may have changed the particles.
  double zero_load_radius = 0;

  ContactHistory seen_from_partner() const {
    ContactHistory h = *this;
    h.tangential_displacement = -h.tangential_displacement;
    return h;
  }
};

// Turns a history spring into the current tangent plane (normal part projected out, length kept)
// and about n by the rotation of the contact frame over the step, `frame_turn` = twist_rate dt
// [rad] (so a pair turning as a rigid body carries its springs along: frame indifference).
// The linear model's form (std::cos and std::sin, as it always had).
inline void rotate_into_tangent_plane(Eigen::Vector3d& spring, const Eigen::Vector3d& n, double frame_turn) {
  const double len2 = spring.squaredNorm();
  if (len2 > 0) {
    spring -= spring.dot(n) * n;
    const double projected_len2 = spring.squaredNorm();
    if (projected_len2 > 0) spring *= std::sqrt(len2 / projected_len2);
    if (frame_turn != 0) {
      spring = std::cos(frame_turn) * spring + std::sin(frame_turn) * n.cross(spring);
    }
  }
}

// cos and sin of the small rotation of the contact frame over one step, for
// rotate_into_tangent_plane below: the Taylor series where it is exact to double precision
// (|angle| < 1e-2: the first terms left out are angle^6 / 720 < 2e-15 and angle^7 / 5040), the
// library functions otherwise. omega dt is far below 1e-2 in a stable step, so the hot loop skips
// the sincos call.
struct FrameTurn {
  double cos = 1, sin = 0;
  explicit FrameTurn(double angle) {
    if (std::abs(angle) < 1e-2) {
      const double a2 = angle * angle;
      cos = 1.0 - a2 * (0.5 - a2 * (1.0 / 24.0));
      sin = angle * (1.0 - a2 * (1.0 / 6.0 - a2 * (1.0 / 120.0)));
    } else {
      cos = std::cos(angle);
      sin = std::sin(angle);
    }
  }
};

// As rotate_into_tangent_plane with the turn given by its cos and sin (one evaluation for all
// the springs of a contact).
inline void rotate_into_tangent_plane(Eigen::Vector3d& spring, const Eigen::Vector3d& n, const FrameTurn& turn) {
  const double len2 = spring.squaredNorm();
  if (len2 > 0) {
    spring -= spring.dot(n) * n;
    const double projected_len2 = spring.squaredNorm();
    if (projected_len2 > 0) spring *= std::sqrt(len2 / projected_len2);
    if (turn.sin != 0) spring = turn.cos * spring + turn.sin * n.cross(spring);
  }
}

}  // namespace dem
