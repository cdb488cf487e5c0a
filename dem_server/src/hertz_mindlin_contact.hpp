// Hertz-Mindlin contact: non-adhesive Hertz normal force, Mindlin (no-slip) tangential stiffness
// with a Coulomb limit. The standard granular DEM model (e.g. LIGGGHTS "hertz", Di Renzo &
// Di Maio 2004, Chem. Eng. Sci. 59, 525), here with one material for all particles and walls.
//
// Effective quantities (physics.md section 4, one material E, nu for both bodies; a wall has the
// same material and an infinite radius): 1/R* = 1/R_i + 1/R_j, E* = E / (2 (1 - nu^2)),
// G* = E / (4 (2 - nu)(1 + nu)), 1/m* = 1/m_i + 1/m_j.
//
// Normal: contact radius a = sqrt(R* delta), elastic force F_ne = (4/3) E* sqrt(R*) delta^(3/2)
// = (4/3) E* a delta, repulsive along n, for delta > 0 (the contact forms and breaks at zero
// overlap). Damping, the standard DEM form
//   F_nd = -eta_N v_n,  eta_N = 2 sqrt(5/6) |beta| sqrt(S_n m*),  S_n = 2 E* a,
//   beta = ln e / sqrt(ln^2 e + pi^2),
// chosen over the Tsuji fit because for Hertz the damping eta ~ delta^(1/4) makes e independent
// of the impact speed and this beta(e) reproduces e exactly (checked by a fine RK4 integration of
// the contact ODE to 1e-6 for e in [0.05, 0.99]; the Tsuji polynomial is a fit of the same law,
// off by up to 4 % at e = 0.05, and needs sqrt(2 m* k_N) instead of sqrt(m* k_N) to match).
// The total normal force is not clamped: that exact restitution holds for the unclamped dashpot,
// which pulls slightly just before separation (as in the standard model).
// Tangential (Mindlin): k_t = 8 G* a, dashpot eta_t = 2 sqrt(5/6) |beta| sqrt(S_t m*) with
// S_t = k_t; F_t = -k_t xi - eta_t v_t with xi the tangential spring of the contact history (rotated
// into the current tangent plane each step, incremented by v_t dt at the half step), limited to
// mu F_ne (the elastic normal force, as Marshall's limit mu |F_ne + 2 F_C| with F_C = 0); when
// sliding F_t is set to the limit along its trial direction and xi = -F_t / k_t.
// No rolling or twisting resistance.
//
// Units: SI (m, kg, s, N, Pa).
#pragma once

#include <Eigen/Core>

#include <cmath>
#include <numbers>
#include <optional>
#include <string_view>

#include "contact_common.hpp"
#include "dem/dem.hpp"

namespace dem {

// Effective moduli of two bodies of one material (physics.md section 4).
inline double effective_youngs_modulus(double youngs_modulus, double poisson_ratio) {
  return youngs_modulus / (2.0 * (1.0 - poisson_ratio * poisson_ratio));  // 1/E* = 2 (1-nu^2)/E
}
inline double effective_shear_modulus(double youngs_modulus, double poisson_ratio) {
  return youngs_modulus / (4.0 * (2.0 - poisson_ratio) * (1.0 + poisson_ratio));
}

// The effective moduli of the parameters, when they are not both finite (E near the largest
// double, or nu near -1): the problem, named after youngs_modulus.
inline std::optional<DerivedProblem> moduli_problem(const ContactParams& c) {
  const double e_star = effective_youngs_modulus(c.youngs_modulus, c.poisson_ratio);
  const double g_star = effective_shear_modulus(c.youngs_modulus, c.poisson_ratio);
  if (is_normal_positive(e_star) && is_normal_positive(g_star)) return std::nullopt;
  return DerivedProblem{"youngs_modulus", "of " + format_number(c.youngs_modulus) + " Pa with poisson_ratio " +
                                              format_number(c.poisson_ratio) +
                                              " gives the effective moduli E* = " + format_number(e_star) +
                                              " Pa and G* = " + format_number(g_star) + " Pa: not both finite"};
}

// Hertz collision of two bodies at the relative normal speed v (elastic, physics.md section 4's
// E*): largest overlap delta_max = (15 m* v^2 / (16 E* sqrt(R*)))^(2/5), duration
// t_c = 2 (delta_max / v) integral_0^1 dx / sqrt(1 - x^(5/2)) = 2.9433 delta_max / v, that is
// 2.8683 (m*^2 / (R* E*^2 v))^(1/5) (the constants: 2 B(2/5, 1/2) / 5 and (15/16)^(2/5)).
inline constexpr double kHertzDurationFactor = 2.8682656991953315;
inline constexpr double kHertzOverlapFactor = 0.9745149602290473;

// The contact time of a Hertz contact (also JKR's without adhesion): the collision at the impact
// speed, or without one the half period at the stiffness (4/3) E* a of an overlap of 1 % of R*
// (a = R*/10).
inline ContactTime hertz_contact_time(double effective_modulus, const ContactCase& c) {
  ContactTime t;
  const double m = c.reduced_mass, r = c.effective_radius, v = c.impact_speed;
  if (v > 0) {
    const double mass_per_modulus = std::pow(m / effective_modulus, 0.4);  // no m*^2: it may overflow
    t.seconds = kHertzDurationFactor * mass_per_modulus * std::pow(r, -0.2) * std::pow(v, -0.2);
    t.peak_overlap = kHertzOverlapFactor * mass_per_modulus * std::pow(r, -0.2) * std::pow(v, 0.8);
    t.basis = ContactTimeBasis::kImpact;
  } else {
    t.stiffness = 4.0 / 3.0 * effective_modulus * (0.1 * r);
    t.seconds = std::numbers::pi * std::sqrt(m / t.stiffness);
    t.basis = ContactTimeBasis::kNoSpeed;
  }
  return t;
}

// The normal force and energy at an overlap of R* (a = R*), the Mindlin spring and the dashpots
// there, as the Hertz and JKR models compute them.
inline std::optional<DerivedProblem> hertz_range_problem(double effective_modulus, double effective_shear_modulus,
                                                         const ContactCase& c) {
  const double r = c.effective_radius;
  const double force = (4.0 / 3.0) * effective_modulus * r * r;
  const double energy = 0.4 * force * r;
  const double eta = std::sqrt(2.0 * effective_modulus * r * c.reduced_mass);
  const double kt = 8.0 * effective_shear_modulus * r;
  const double eta_t = std::sqrt(kt * c.reduced_mass);
  if (std::isfinite(force) && std::isfinite(energy) && std::isfinite(eta) && std::isfinite(eta_t)) return std::nullopt;
  return DerivedProblem{"youngs_modulus",
                        "gives E* = " + format_number(effective_modulus) + " Pa; with R* = " + format_number(r) +
                            " m and m* = " + format_number(c.reduced_mass) +
                            " kg a contact at an overlap of R* has a force of " + format_number(force) +
                            " N, an energy of " + format_number(energy) + " J and a damping of " + format_number(eta) +
                            " kg/s: not all finite numbers"};
}

// |beta(e)| = -ln e / sqrt(ln^2 e + pi^2) of the standard Hertzian dashpot; 0 for e = 1.
inline double hertz_damping_beta(double restitution) {
  const double l = std::log(restitution);
  return -l / std::sqrt(l * l + std::numbers::pi * std::numbers::pi);
}

struct HertzMindlin {
  static constexpr std::string_view kName = kHertzMindlin;
  static constexpr bool kAdhesive = false;
  static constexpr bool kResistsRollingAndTwisting = false;

  double effective_modulus = 0;        // E* [Pa]
  double effective_shear_modulus = 0;  // G* [Pa]
  double damping_factor = 0;           // 2 sqrt(5/6) |beta(e)|
  double friction = 0;                 // mu_f

  static std::optional<DerivedProblem> params_problem(const ContactParams& c) {
    if (auto problem = contact_range_problem(kName, c)) return problem;
    return moduli_problem(c);
  }

  static HertzMindlin from_params(const ContactParams& c) {
    throw_if(params_problem(c));
    HertzMindlin m;
    m.effective_modulus = effective_youngs_modulus(c.youngs_modulus, c.poisson_ratio);
    m.effective_shear_modulus = dem::effective_shear_modulus(c.youngs_modulus, c.poisson_ratio);
    m.damping_factor = 2.0 * std::sqrt(5.0 / 6.0) * hertz_damping_beta(c.restitution);
    m.friction = c.friction;
    return m;
  }

  double break_separation(double /*effective_radius*/, double /*surface_energy*/) const { return 0.0; }

  ContactTime contact_time(const ContactCase& c) const { return hertz_contact_time(effective_modulus, c); }

  std::optional<DerivedProblem> range_problem(const ContactCase& c) const {
    return hertz_range_problem(effective_modulus, effective_shear_modulus, c);
  }

  // Elastic normal force (4/3) E* sqrt(R*) delta^(3/2) [N]; 0 for delta <= 0.
  double normal_elastic_force(double effective_radius, double overlap) const {
    if (!(overlap > 0)) return 0.0;
    return (4.0 / 3.0) * effective_modulus * std::sqrt(effective_radius * overlap) * overlap;
  }

  ContactLoad operator()(const ContactKinematics& c, double dt, ContactHistory& history) const {
    const Eigen::Vector3d& n = c.normal;
    const double delta = c.overlap > 0 ? c.overlap : 0.0;
    const double a = std::sqrt(c.effective_radius * delta);  // contact radius [m]
    const double fne = (4.0 / 3.0) * effective_modulus * a * delta;
    const double eta_n = damping_factor * std::sqrt(2.0 * effective_modulus * a * c.reduced_mass);
    const double fn = fne - eta_n * c.normal_velocity;

    const double kt = 8.0 * effective_shear_modulus * a;
    const double eta_t = damping_factor * std::sqrt(kt * c.reduced_mass);
    const Eigen::Vector3d vt = c.relative_velocity - c.relative_velocity.dot(n) * n;
    Eigen::Vector3d& xi = history.tangential_displacement;
    rotate_into_tangent_plane(xi, n, FrameTurn(c.twist_rate * dt));
    xi += vt * dt;
    Eigen::Vector3d ft = -kt * xi - eta_t * vt;
    const double ft_max = friction * fne;
    const double ft_len2 = ft.squaredNorm();
    if (ft_len2 > ft_max * ft_max) {  // sliding: force at the Coulomb limit, spring rescaled to it
      ft *= ft_max / std::sqrt(ft_len2);
      xi = kt > 0 ? Eigen::Vector3d(-ft / kt) : Eigen::Vector3d::Zero();
    }
    const double energy = 0.4 * fne * delta + 0.5 * kt * xi.squaredNorm();
    return {fn * n, ft, energy};
  }
};

}  // namespace dem
