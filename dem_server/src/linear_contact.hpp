// Linear spring-dashpot contact with a Coulomb-limited tangential spring.
//
// Normal (paper Wang et al. 2023, Eq. 19): F_n = max(0, k_N delta - eta_N v_n) along n, with
// v_n the relative normal velocity (negative while approaching; the force loop passes the value
// predicted at the full step) and eta_N = 2 zeta sqrt(m* k_N). The clamp to
// F_n >= 0 removes the small tension the plain dashpot gives just before separation; zeta is then
// chosen so that the clamped model has the requested restitution e (clamped_damping_ratio below).
// Tangential (spring-dashpot-slider, Eq. 21 without adhesion): F_t = -k_T xi - eta_T v_t with
// eta_T = eta_N, |F_t| <= mu |F_n|. xi is the accumulated tangential displacement (contact
// history): each step it is rotated into the current tangent plane (normal part projected out,
// length kept) and about n by the mean spin of the pair about n times dt (so a pair turning as a
// rigid body carries its spring along: frame indifference), then incremented by v_t dt (v_t at
// the half step).
// When sliding, F_t is set to the limit along its trial direction and the spring rescaled to
// carry it alone: xi = -F_t / k_T (the dashpot part is dropped while sliding).
//
// Non-adhesive: contacts form and break at zero overlap; no rolling or twisting resistance.
//
// Units: SI (m, kg, s, N). The model is a plain value type the force loop calls statically.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>  // cross products

#include <algorithm>
#include <cmath>
#include <numbers>
#include <optional>
#include <stdexcept>
#include <string_view>

#include "contact_common.hpp"
#include "dem/dem.hpp"

namespace dem {

// Restitution of the linear dashpot clamped to non-negative force, as a function of the damping
// ratio zeta = eta / (2 sqrt(m* k)). The contact starts at delta = 0 with approach speed v0; the
// unclamped solution delta(t) is integrated in closed form; the clamped contact ends when
// k delta + eta d(delta)/dt = 0 (the force reaches zero), after which the particle flies freely;
// e = -(d delta/dt)/v0 at that time (Schwager & Poeschel 2007, Phys. Rev. E 78, 051304, Sec. III).
inline double clamped_dashpot_restitution(double zeta) {
  if (zeta <= 0) return 1.0;
  constexpr double pi = std::numbers::pi;
  if (std::abs(zeta - 1.0) < 1e-9) return std::exp(-2.0);  // critical: force zero at omega_0 t = 2
  if (zeta < 1.0) {
    const double wd = std::sqrt(1.0 - zeta * zeta);
    const double phase = pi - std::atan2(2.0 * zeta * wd, 1.0 - 2.0 * zeta * zeta);
    return -std::exp(-zeta * phase / wd) * (std::cos(phase) - zeta / wd * std::sin(phase));
  }
  const double s = std::sqrt(zeta * zeta - 1.0);
  const double r1 = -zeta + s, r2 = -zeta - s;
  const double t = std::log(r2 / r1) / s;
  return -(r1 * std::exp(r1 * t) - r2 * std::exp(r2 * t)) / (r1 - r2);
}

// Inverse of clamped_dashpot_restitution (monotonically decreasing), by bisection.
inline double clamped_damping_ratio(double restitution) {
  if (!(restitution > 0 && restitution <= 1)) {
    throw std::invalid_argument("restitution must be in (0, 1]");
  }
  if (restitution == 1.0) return 0.0;
  double lo = 0.0, hi = 1.0;
  while (clamped_dashpot_restitution(hi) > restitution) hi *= 2.0;
  for (int it = 0; it < 200 && hi - lo > 1e-15 * hi; ++it) {
    const double mid = 0.5 * (lo + hi);
    (clamped_dashpot_restitution(mid) > restitution ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

struct LinearSpringDashpot {
  static constexpr std::string_view kName = kLinear;
  static constexpr bool kAdhesive = false;
  static constexpr bool kResistsRollingAndTwisting = false;

  double normal_stiffness = 0;      // k_N [N/m]
  double tangential_stiffness = 0;  // k_T [N/m]
  double damping_ratio = 0;         // zeta: eta_N = 2 zeta sqrt(m* k_N)
  double friction = 0;              // mu_f

  // The parameters' ranges; then the damping ratio, whose bisection fails for a restitution
  // below about 1e-14 (the clamped restitution of a large zeta is no longer representable).
  static std::optional<DerivedProblem> params_problem(const ContactParams& c) {
    if (auto problem = contact_range_problem(kName, c)) return problem;
    const double zeta = clamped_damping_ratio(c.restitution);
    const double back = clamped_dashpot_restitution(zeta);
    if (!std::isfinite(zeta) || !(std::abs(back - c.restitution) <= 1e-6 * c.restitution))
      return DerivedProblem{"restitution", "of " + format_number(c.restitution) +
                                               " is too small for the linear dashpot: no damping ratio that double "
                                               "precision can find returns it; use a restitution of at least 1e-12"};
    return std::nullopt;
  }

  static LinearSpringDashpot from_params(const ContactParams& c) {
    throw_if(params_problem(c));
    LinearSpringDashpot m;
    m.normal_stiffness = c.normal_stiffness;
    m.tangential_stiffness = c.tangential_stiffness > 0 ? c.tangential_stiffness : (2.0 / 7.0) * c.normal_stiffness;
    m.damping_ratio = clamped_damping_ratio(c.restitution);
    m.friction = c.friction;
    return m;
  }

  // The half period pi sqrt(m*/k_N) of the spring, at any speed; a dashpot above half the
  // critical damping (zeta > 1/2) sets the shorter pi m*/eta_N = pi sqrt(m*/k_N) / (2 zeta).
  ContactTime contact_time(const ContactCase& c) const {
    ContactTime t;
    const double period_root = std::sqrt(c.reduced_mass / normal_stiffness);  // sqrt(m*/k_N)
    t.stiffness = normal_stiffness;
    t.seconds = std::numbers::pi * period_root;
    if (damping_ratio > 0.5) {
      t.seconds /= 2 * damping_ratio;
      t.basis = ContactTimeBasis::kDamping;
    }
    t.peak_overlap = c.impact_speed * period_root;
    return t;
  }

  // The force and energy of the springs at a displacement of R*, and the dashpot, as
  // operator() computes them.
  std::optional<DerivedProblem> range_problem(const ContactCase& c) const {
    const double r = c.effective_radius;
    const double force = std::max(normal_stiffness, tangential_stiffness) * r;
    const double energy = 0.5 * force * r;
    const double eta = 2.0 * damping_ratio * std::sqrt(c.reduced_mass * normal_stiffness);
    if (std::isfinite(force) && std::isfinite(energy) && std::isfinite(eta)) return std::nullopt;
    return DerivedProblem{"normal_stiffness",
                          "of " + format_number(normal_stiffness) + " N/m with R* = " + format_number(r) +
                              " m and m* = " + format_number(c.reduced_mass) + " kg gives a force k R* of " +
                              format_number(force) + " N, an energy of " + format_number(energy) +
                              " J and a damping of " + format_number(eta) + " kg/s: not all finite numbers"};
  }

  // A contact breaks as soon as the overlap is gone.
  double break_separation(double /*effective_radius*/, double /*surface_energy*/) const { return 0.0; }

  // `history.tangential_displacement` is xi, updated in place; `dt` is the step over which it
  // accumulates (0 when the forces of an unchanged state are only re-evaluated).
  ContactLoad operator()(const ContactKinematics& c, double dt, ContactHistory& history) const {
    const Eigen::Vector3d& n = c.normal;
    const double eta = 2.0 * damping_ratio * std::sqrt(c.reduced_mass * normal_stiffness);
    const double fn = std::max(0.0, normal_stiffness * c.overlap - eta * c.normal_velocity);  // no tension
    const Eigen::Vector3d vt = c.relative_velocity - c.relative_velocity.dot(n) * n;

    Eigen::Vector3d& xi = history.tangential_displacement;
    rotate_into_tangent_plane(xi, n, c.twist_rate * dt);
    xi += vt * dt;
    Eigen::Vector3d ft = -tangential_stiffness * xi - eta * vt;
    const double ft_max = friction * fn;
    const double ft_len2 = ft.squaredNorm();
    if (ft_len2 > ft_max * ft_max) {  // sliding: force at the Coulomb limit, spring rescaled to it
      ft *= ft_max / std::sqrt(ft_len2);
      xi = tangential_stiffness > 0 ? Eigen::Vector3d(-ft / tangential_stiffness) : Eigen::Vector3d::Zero();
    }
    const double energy =
        0.5 * normal_stiffness * c.overlap * c.overlap + 0.5 * tangential_stiffness * xi.squaredNorm();
    return {fn * n, ft, energy};
  }
};

}  // namespace dem
