// JKR adhesive contact in Marshall's form (Marshall 2009, J. Comput. Phys. 228, 1541), as in the
// paper (Wang et al. 2023, Eqs. 17-23) and physics.md section 4, with sliding, twisting and
// rolling resistance.
//
// Effective quantities (one material E, nu for all particles; a wall has the same material and an
// infinite radius): 1/R* = 1/R_i + 1/R_j (R for a wall), E* = E / (2 (1 - nu^2)),
// G* = E / (4 (2 - nu)(1 + nu)), 1/m* = 1/m_i + 1/m_j. gamma is the surface energy of the contact
// (the particles' for a pair, the wall's for a wall contact; 0 for a non-adhesive wall).
//
// Normal (Eq. 20): F_C = 3 pi gamma R*, a0 = (9 pi gamma R*^2 / E*)^(1/3),
// delta_C = a0^2 / (2 6^(1/3) R*). The contact radius a follows from the overlap delta by
//   delta / delta_C = 6^(1/3) [2 (a/a0)^2 - (4/3) (a/a0)^(1/2)],
// solved for s = sqrt(a/a0) (a quartic 2 s^4 - (4/3) s = delta / (6^(1/3) delta_C), increasing and
// convex on the stable branch s > 6^(-1/3)) by Newton's method, warm-started from the contact
// history (2-3 iterations a sub-step), started from an upper bound of the root for a new contact
// (so the iterates decrease monotonically), falling back to bisection (jkr::solve_radius_root).
// The elastic force, repulsive positive along n, is F_ne / F_C = 4 (a/a0)^3 - 4 (a/a0)^(3/2).
// Damping F_nd = -eta_N v_n with eta_N = alpha(e) sqrt(2 m* k_N), k_N = (4/3) E* a, alpha(e) the
// Tsuji fit of physics.md section 4. physics.md (and Marshall's form) write sqrt(m* k_N); with
// that the dashpot does not return the e it is given: a Hertz (gamma = 0) collision rebounds
// with 0.699 for e = 0.6 (16 % high; 0.235 for e = 0.1, 0.928 for e = 0.9; an RK4 solution of
// the contact ODE in tests/unit/test_jkr.cpp agrees). The fit was made for sqrt(2 m* k_N): with
// it the rebound is within 0.5 % of e for e in [0.1, 0.95] (LAMMPS granular PR #5113 found the
// same factor sqrt(2) against Tsuji's data). We take the factor so a scene's restitution holds.
// gamma = 0 skips all adhesion work: a = sqrt(R* delta), F_ne = (4/3) E* a delta (Hertz).
//
// Breaking rule (hysteresis): a contact forms when the spheres touch (delta > 0) and, once formed,
// holds in tension until delta < -delta_C (Marshall's rule; break_separation() = delta_C). Along
// the way the tension peaks at F_C (at delta = -0.4807 delta_C) and is -(5/9) F_C at breaking, so
// a quasi-static pull needs F_C to separate the pair. Chosen over breaking at the largest tension
// because it is the JKR energy balance Marshall uses and the one the paper cites, and because under
// load control both rules give the same pull-off force F_C; the energy between -0.48 delta_C and
// -delta_C is dissipated at breaking (part of the adhesive hysteresis loss).
//
// Sliding (Eq. 21): F_s = -k_T xi_s - eta_T v_s, k_T = 8 G* a, eta_T = eta_N; slips when
// |F_s| > mu_f |F_ne + 2 F_C|, the force is then set to the limit along its trial direction and
// the spring rescaled to carry it alone, xi_s = -F_s / k_T.
// Twisting (Eq. 22): M_t = -k_Q theta_t - eta_Q Omega_t along n, Omega_t = (omega_i - omega_j).n,
// k_Q = k_T a^2 / 2, eta_Q = eta_T a^2 / 2, limit (2/3) a mu_f |F_ne + 2 F_C|, theta_t rescaled
// to carry the limit when slipping.
// Rolling (Eq. 23): rolling velocity as Marshall defines it, v_R = -R* (omega_i - omega_j) x n
// (the paper and physics.md leave it undefined); xi_R = integral of v_R dt, torque on particle i
// M_r = k_R n x xi_R (magnitude k_R |xi_R|, opposing the relative rolling; particle j gets
// -M_r), k_R = 4 F_C (a/a0)^(3/2). The spring is limited to xi_crit = critical rolling angle R*,
// so |M_r| <= M_r,crit = k_R xi_crit. No rolling dashpot (physics.md: M_r = -k_R xi_R; the
// paper's eta_r term is not given a value). Without adhesion k_R = 0: no rolling resistance.
// The springs xi_s, xi_R, theta_t live in the contact history; xi_s and xi_R are rotated into the
// current tangent plane every sub-step (and about n with the mean spin of the pair), then
// incremented with the half-step velocities.
//
// Units: SI (m, kg, s, N, N m, Pa, J/m^2).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <string_view>

#include "contact_common.hpp"
#include "dem/dem.hpp"
#include "hertz_mindlin_contact.hpp"  // effective moduli

namespace dem {

// Tsuji et al. (1992) fit of the damping coefficient as physics.md section 4 gives it,
// alpha(0.6) = 0.2533; alpha(1) is set to 0 (elastic; the polynomial leaves 3e-4).
inline double tsuji_alpha(double e) {
  if (e >= 1.0) return 0.0;
  return 1.2728 + e * (-4.2783 + e * (11.087 + e * (-22.348 + e * (27.467 + e * (-18.022 + e * 4.8218)))));
}

namespace jkr {

inline constexpr double kCbrt6 = 1.8171205928321397;          // 6^(1/3)
inline constexpr double kBreakRoot = 0.5503212081491045;      // s = sqrt(a/a0) at delta = -delta_C
inline constexpr double kFormationRoot = 0.8735804647362989;  // s at delta = 0: (2/3)^(1/3)

struct Scales {
  double pull_off_force;    // F_C = 3 pi gamma R [N]
  double zero_load_radius;  // a0 = (9 pi gamma R^2 / E)^(1/3) [m]
  double critical_overlap;  // delta_C = a0^2 / (2 6^(1/3) R) [m]
};

// a0 for the effective radius R and modulus E, gamma > 0 (a cube root).
inline double zero_load_radius(double effective_radius, double effective_modulus, double surface_energy) {
  const double r = effective_radius;
  return std::cbrt(9.0 * std::numbers::pi * surface_energy * r * r / effective_modulus);
}

// The scales from a0 (no cube root).
inline Scales scales_from(double zero_load_radius_value, double effective_radius, double surface_energy) {
  const double a0 = zero_load_radius_value, r = effective_radius;
  return {3.0 * std::numbers::pi * surface_energy * r, a0, a0 * a0 / (2.0 * kCbrt6 * r)};
}

inline Scales scales(double effective_radius, double effective_modulus, double surface_energy) {
  return scales_from(zero_load_radius(effective_radius, effective_modulus, surface_energy), effective_radius,
                     surface_energy);
}

// delta / delta_C and F_ne / F_C as functions of s = sqrt(a / a0).
constexpr double overlap_ratio(double s) { return kCbrt6 * (2.0 * s * s * s * s - (4.0 / 3.0) * s); }
constexpr double force_ratio(double s) {
  const double s3 = s * s * s;
  return 4.0 * s3 * (s3 - 1.0);
}

// Work of the elastic-adhesive force along the stable branch, integral of F_ne d(delta) from the
// formation of the contact (delta = 0, s = kFormationRoot) to the state s, over F_C delta_C:
// with x = a/a0, 6^(1/3) [(16/5) x^5 - (16/3) x^(7/2) + (4/3) x^2] minus its value at formation.
constexpr double energy_polynomial(double s) {
  const double s2 = s * s, s4 = s2 * s2;
  return kCbrt6 * ((16.0 / 5.0) * s4 * s4 * s2 - (16.0 / 3.0) * s4 * s2 * s + (4.0 / 3.0) * s4);
}
constexpr double energy_ratio(double s) { return energy_polynomial(s) - energy_polynomial(kFormationRoot); }

// Solves overlap_ratio(s) = delta / delta_C on the stable branch s >= kBreakRoot. `warm_start` is
// the root of the last sub-step (0 or anything out of range: none). Returns kBreakRoot for
// delta / delta_C <= -1 (the breaking point, reached only by round-off). `iterations`, if given,
// receives the number of Newton (plus bisection) steps taken.
inline double solve_radius_root(double overlap_ratio_value, double warm_start, int* iterations = nullptr) {
  constexpr int kMaxNewton = 40;                       // from the bound near the double root at the breaking point
                                                       // Newton halves the error; 40 steps reach 1e-12 from there
  constexpr double kTolerance = 1e-12;                 // relative error of s left after the last step
  const double target = overlap_ratio_value / kCbrt6;  // 2 s^4 - (4/3) s, >= -kBreakRoot
  int count = 0;
  auto done = [&](double s) {
    if (iterations) *iterations = count;
    return s;
  };
  if (target <= -kBreakRoot) return done(kBreakRoot);
  if (!std::isfinite(target)) return done(target);
  // An upper bound of the root: g(1) >= 0 when target <= 2/3; else s_up = (1.5 target)^(1/4) gives
  // 2 s^4 - (4/3) s - target = 2 target - (4/3) s_up >= 0.
  const double upper = target <= 2.0 / 3.0 ? 1.0 : std::sqrt(std::sqrt(1.5 * target));
  double s = (warm_start > kBreakRoot && warm_start <= upper) ? warm_start : upper;
  for (; count < kMaxNewton;) {
    ++count;
    const double s3 = s * s * s;
    const double g = 2.0 * s3 * s - (4.0 / 3.0) * s - target;
    const double slope = 8.0 * s3 - 4.0 / 3.0;  // > 0 on the stable branch
    double next = s - g / slope;
    // g is convex: from the right of the root the iterates decrease to it; from the left a step
    // lands right of it, possibly far when the slope is small; the bound keeps it in range.
    if (next > upper) next = upper;
    if (!(next > kBreakRoot)) break;  // round-off at the double root: bisect
    const double step = s - next;
    s = next;
    // Error left after the step, (g'' / 2 g') step^2 = 12 s^2 step^2 / slope: converged when it
    // is below the tolerance (also a fair estimate in the linear regime near the double root).
    if (12.0 * s * step * step <= kTolerance * slope) return done(s);
  }
  double lo = kBreakRoot, hi = upper;  // g(lo) <= 0 <= g(hi)
  for (int it = 0; it < 200 && hi - lo > 1e-15 * hi; ++it, ++count) {
    const double mid = 0.5 * (lo + hi);
    const double g = 2.0 * mid * mid * mid * mid - (4.0 / 3.0) * mid - target;
    (g < 0 ? lo : hi) = mid;
  }
  return done(0.5 * (lo + hi));
}

}  // namespace jkr

struct JkrContact {
  static constexpr std::string_view kName = kJkr;
  static constexpr bool kAdhesive = true;
  static constexpr bool kResistsRollingAndTwisting = true;

  double effective_modulus = 0;        // E* [Pa]
  double effective_shear_modulus = 0;  // G* [Pa]
  double damping_alpha = 0;            // alpha(e)
  double friction = 0;                 // mu_f
  double critical_rolling_angle = 0;   // [rad]

  static std::optional<DerivedProblem> params_problem(const ContactParams& c) {
    if (auto problem = contact_range_problem(kName, c)) return problem;
    return moduli_problem(c);
  }

  static JkrContact from_params(const ContactParams& c) {
    throw_if(params_problem(c));
    JkrContact m;
    m.effective_modulus = effective_youngs_modulus(c.youngs_modulus, c.poisson_ratio);
    m.effective_shear_modulus = dem::effective_shear_modulus(c.youngs_modulus, c.poisson_ratio);
    m.damping_alpha = tsuji_alpha(c.restitution);
    m.friction = c.friction;
    m.critical_rolling_angle = c.critical_rolling_angle;
    return m;
  }

  // Marshall's rule: a formed contact holds down to delta = -delta_C.
  double break_separation(double effective_radius, double surface_energy) const {
    if (!(surface_energy > 0)) return 0.0;
    return jkr::scales(effective_radius, effective_modulus, surface_energy).critical_overlap;
  }

  // Hertz's (the collision at the impact speed), and with adhesion no longer than the half period
  // pi sqrt(m*/k0) at the stiffness k0 = (4/3) E* a0 of zero load: an adhesive contact holds
  // there, stiff however slowly the particles met.
  ContactTime contact_time(const ContactCase& c) const {
    ContactTime t = hertz_contact_time(effective_modulus, c);
    if (!(c.surface_energy > 0)) return t;
    const double a0 = jkr::zero_load_radius(c.effective_radius, effective_modulus, c.surface_energy);
    const double k0 = 4.0 / 3.0 * effective_modulus * a0;
    const double held = std::numbers::pi * std::sqrt(c.reduced_mass / k0);
    t.zero_load_radius = a0;
    if (held < t.seconds) {
      t.seconds = held;
      t.stiffness = k0;
      t.basis = ContactTimeBasis::kAdhesion;
    }
    return t;
  }

  // Hertz's, then the adhesion's scales as operator() computes them: F_C, a0, delta_C, the work
  // F_C delta_C (the stored energy is a few times it) and the rolling stiffness 4 F_C.
  std::optional<DerivedProblem> range_problem(const ContactCase& c) const {
    if (auto problem = hertz_range_problem(effective_modulus, effective_shear_modulus, c)) return problem;
    if (!(c.surface_energy > 0)) return std::nullopt;
    const jkr::Scales sc = jkr::scales(c.effective_radius, effective_modulus, c.surface_energy);
    const double work = sc.pull_off_force * sc.critical_overlap;
    if (std::isfinite(4.0 * sc.pull_off_force) && is_normal_positive(sc.zero_load_radius) &&
        is_normal_positive(sc.critical_overlap) && std::isfinite(work))
      return std::nullopt;
    return DerivedProblem{"surface_energy",
                          "of " + format_number(c.surface_energy) +
                              " J/m^2 with R* = " + format_number(c.effective_radius) +
                              " m gives a pull-off force F_C = " + format_number(sc.pull_off_force) +
                              " N, a zero-load radius a0 = " + format_number(sc.zero_load_radius) +
                              " m, a critical overlap delta_C = " + format_number(sc.critical_overlap) +
                              " m and a work F_C delta_C = " + format_number(work) + " J: not all finite and positive"};
  }

  ContactLoad operator()(const ContactKinematics& c, double dt, ContactHistory& history) const {
    const Eigen::Vector3d& n = c.normal;
    const double r = c.effective_radius;

    // Normal: contact radius, elastic-adhesive force, stored work.
    double a, fne, pull_off = 0, root32 = 0, normal_energy;
    if (c.surface_energy > 0) {
      if (!(history.zero_load_radius > 0)) {
        history.zero_load_radius = jkr::zero_load_radius(r, effective_modulus, c.surface_energy);
      }
      const jkr::Scales sc = jkr::scales_from(history.zero_load_radius, r, c.surface_energy);
      const double s = jkr::solve_radius_root(c.overlap / sc.critical_overlap, history.contact_radius_root);
      history.contact_radius_root = s;
      pull_off = sc.pull_off_force;
      root32 = s * s * s;  // (a/a0)^(3/2)
      a = s * s * sc.zero_load_radius;
      fne = pull_off * 4.0 * root32 * (root32 - 1.0);
      normal_energy = pull_off * sc.critical_overlap * jkr::energy_ratio(s);
    } else {  // no adhesion: Hertz, no root solve
      const double delta = c.overlap > 0 ? c.overlap : 0.0;
      a = std::sqrt(r * delta);
      fne = (4.0 / 3.0) * effective_modulus * a * delta;
      normal_energy = 0.4 * fne * delta;
    }
    const double kn = (4.0 / 3.0) * effective_modulus * a;
    const double eta_n = damping_alpha * std::sqrt(2 * c.reduced_mass * kn);  // see the file header
    const double fn = fne - eta_n * c.normal_velocity;
    const double load = friction * std::abs(fne + 2.0 * pull_off);  // mu_f |F_ne + 2 F_C|

    // Sliding.
    const double kt = 8.0 * effective_shear_modulus * a, eta_t = eta_n;
    const FrameTurn frame_turn(c.twist_rate * dt);
    const Eigen::Vector3d vt = c.relative_velocity - c.relative_velocity.dot(n) * n;
    Eigen::Vector3d& xi = history.tangential_displacement;
    rotate_into_tangent_plane(xi, n, frame_turn);
    xi += vt * dt;
    Eigen::Vector3d ft = -kt * xi - eta_t * vt;
    const double ft_len2 = ft.squaredNorm();
    if (ft_len2 > load * load) {
      ft *= load / std::sqrt(ft_len2);
      xi = kt > 0 ? Eigen::Vector3d(-ft / kt) : Eigen::Vector3d::Zero();
    }

    // Twisting.
    const double kq = 0.5 * kt * a * a, eta_q = 0.5 * eta_t * a * a;
    const double spin = c.relative_angular_velocity.dot(n);
    double& theta = history.twist_angle;
    theta += spin * dt;
    double mt = -kq * theta - eta_q * spin;
    const double mt_max = (2.0 / 3.0) * a * load;
    if (std::abs(mt) > mt_max) {
      mt = std::copysign(mt_max, mt);
      theta = kq > 0 ? -mt / kq : 0.0;
    }
    Eigen::Vector3d torque = mt * n;

    // Rolling (adhesive contacts only: k_R = 4 F_C (a/a0)^(3/2)).
    double rolling_energy = 0;
    if (pull_off > 0) {
      const double kr = 4.0 * pull_off * root32;
      Eigen::Vector3d& xr = history.rolling_displacement;
      rotate_into_tangent_plane(xr, n, frame_turn);
      xr -= (r * dt) * c.relative_angular_velocity.cross(n);  // v_R = -R* (w_i - w_j) x n
      const double xr_max = critical_rolling_angle * r;
      const double xr_len2 = xr.squaredNorm();
      if (xr_len2 > xr_max * xr_max) xr *= xr_max / std::sqrt(xr_len2);
      torque += kr * n.cross(xr);
      rolling_energy = 0.5 * kr / r * xr.squaredNorm();
    }

    const double energy = normal_energy + 0.5 * kt * xi.squaredNorm() + 0.5 * kq * theta * theta + rolling_energy;
    return {fn * n, ft, energy, torque};
  }
};

}  // namespace dem
