// Tests of the JKR adhesive contact model (dem_server/src/jkr_contact.hpp): the Marshall (2009)
// relations of physics.md section 4 and the paper's Eq. 20, the contact-radius solve, the
// breaking rule, and sliding, twisting and rolling resistance (Eqs. 21-23) through DemSystem.
// Every tolerance states why it has its size.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <random>
#include <vector>

#include "dem/dem.hpp"
#include "dem_test_helpers.hpp"
#include "jkr_contact.hpp"

namespace {

using dem::ContactHistory;
using dem::ContactKinematics;
using dem::DemSetup;
using dem::DemSystem;
using dem::JkrContact;
using dem::Motion;
using dem::ParticleInit;
using dem::PlaneWall;
using dem::Vec3;
namespace jkr = dem::jkr;

constexpr double kPi = std::numbers::pi;

// ---------------------------------------------------------------------------------------------
// The relations of physics.md section 4

TEST(JkrTheory, ConstantsAreTheExactRoots) {
  // Literal constants in jkr_contact.hpp against their definitions: double round-off.
  EXPECT_NEAR(jkr::kCbrt6, std::cbrt(6.0), 1e-15);
  EXPECT_NEAR(jkr::kBreakRoot, 1.0 / std::cbrt(6.0), 1e-15);
  EXPECT_NEAR(jkr::kFormationRoot, std::cbrt(2.0 / 3.0), 1e-15);
  // The breaking root is the minimum of delta(a): d(delta)/ds = 0 there, delta = -delta_C.
  EXPECT_NEAR(jkr::overlap_ratio(jkr::kBreakRoot), -1.0, 1e-15);
  EXPECT_NEAR(jkr::overlap_ratio(jkr::kFormationRoot), 0.0, 1e-15);
}

TEST(JkrTheory, CheckPointsOfPhysicsMd) {
  // Exact check points (a/a0 -> delta/delta_C -> F/F_C): 1e-6 relative, the brief's bound; the
  // relations are evaluated in closed form, so what is left is round-off (1e-15).
  auto at = [](double radius_ratio) { return std::sqrt(radius_ratio); };
  // a/a0 = 1: delta/delta_C = (2/3) 6^(1/3) = 1.2114, F = 0.
  EXPECT_NEAR(jkr::overlap_ratio(at(1.0)), (2.0 / 3.0) * std::cbrt(6.0), 1e-6 * 1.2114);
  EXPECT_NEAR(jkr::force_ratio(at(1.0)), 0.0, 1e-15);
  // a/a0 = 2^(-2/3): the largest tension F = -F_C at delta/delta_C = -0.4807.
  const double s_max = at(std::pow(2.0, -2.0 / 3.0));
  EXPECT_NEAR(jkr::force_ratio(s_max), -1.0, 1e-6);
  EXPECT_NEAR(jkr::overlap_ratio(s_max), -0.4807, 0.5e-4);  // printed to 4 decimals
  // a/a0 = 6^(-2/3) at delta = -delta_C: F = -(5/9) F_C.
  EXPECT_NEAR(jkr::force_ratio(jkr::kBreakRoot), -5.0 / 9.0, 1e-6 * 5.0 / 9.0);
}

TEST(JkrTheory, ForceOverlapTableOfPhysicsMd) {
  struct Row {
    double radius_ratio, overlap_ratio, force_ratio;
  };
  const Row table[] = {{0.3029, -1.0000, -0.5556}, {0.5000, -0.8046, -0.9142}, {0.6300, -0.4807, -1.0000},
                       {0.8000, +0.1589, -0.8142}, {1.0000, +1.2114, 0.0000},  {1.2000, +2.5792, +1.6539},
                       {1.5000, +5.2097, +6.1515}};
  for (const Row& row : table) {
    // Forward, a/a0 -> delta/delta_C and F/F_C: the table is printed to 4 decimals (half a unit,
    // 5e-5) and so is its a/a0 (5e-5 times the slope of each relation in a/a0).
    const double s = std::sqrt(row.radius_ratio);
    const double ds = 1e-6;
    const double d_slope = std::abs(jkr::overlap_ratio(std::sqrt(row.radius_ratio + ds)) -
                                    jkr::overlap_ratio(std::sqrt(row.radius_ratio - ds))) /
                           (2 * ds);
    const double f_slope = std::abs(jkr::force_ratio(std::sqrt(row.radius_ratio + ds)) -
                                    jkr::force_ratio(std::sqrt(row.radius_ratio - ds))) /
                           (2 * ds);
    EXPECT_NEAR(jkr::overlap_ratio(s), row.overlap_ratio, 5e-5 + 5e-5 * d_slope) << "a/a0 = " << row.radius_ratio;
    EXPECT_NEAR(jkr::force_ratio(s), row.force_ratio, 5e-5 + 5e-5 * f_slope) << "a/a0 = " << row.radius_ratio;

    // Inverse, delta/delta_C -> a/a0 -> F/F_C by the model's Newton solve (cold start): it must
    // give back a/a0 to 1e-6 relative (the brief's bound; it converges to 1e-10 or better), and
    // F(delta) to 1e-6 relative of F_C.
    const double d = jkr::overlap_ratio(s);
    const double solved = jkr::solve_radius_root(d, 0.0);
    if (row.radius_ratio > 0.31) {  // a/a0 = 0.3029 is the breaking point, checked below
      EXPECT_NEAR(solved * solved, row.radius_ratio, 1e-6 * row.radius_ratio);
      EXPECT_NEAR(jkr::force_ratio(solved), jkr::force_ratio(s), 1e-6);
    }
  }
  // At and beyond the breaking point the solve returns the breaking root.
  EXPECT_EQ(jkr::solve_radius_root(-1.0, 0.0), jkr::kBreakRoot);
  EXPECT_EQ(jkr::solve_radius_root(-1.5, 0.9), jkr::kBreakRoot);
}

TEST(JkrTheory, WorkedNumbersOfPhysicsMd) {
  // Equal spheres of 5 um radius (R = 2.5 um), gamma = 0.05 J/m^2, E = 1e7 Pa (effective).
  // The reference numbers are printed to 5 digits: 1e-4 relative.
  const jkr::Scales s = jkr::scales(2.5e-6, 1e7, 0.05);
  EXPECT_NEAR(s.zero_load_radius, 9.5958e-7, 1e-4 * 9.5958e-7);
  EXPECT_NEAR(s.pull_off_force, 1.1781e-6, 1e-4 * 1.1781e-6);
  EXPECT_NEAR(s.critical_overlap, 1.0135e-7, 1e-4 * 1.0135e-7);
  // Dimensional overlap relation delta = a^2/R - 2 sqrt(pi gamma a / E) at a = a0: 1e-12
  // relative (round-off of two formulas for the same number).
  const double a0 = s.zero_load_radius;
  const double delta0 = a0 * a0 / 2.5e-6 - 2.0 * std::sqrt(kPi * 0.05 * a0 / 1e7);
  EXPECT_NEAR(jkr::overlap_ratio(1.0) * s.critical_overlap, delta0, 1e-12 * delta0);
}

TEST(JkrSolve, ConvergesFromColdAndWarmStarts) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> target(-0.999, 40.0);
  int worst_cold = 0, worst_warm = 0;
  for (int k = 0; k < 2000; ++k) {
    const double d = target(rng);
    int cold = 0;
    const double s = jkr::solve_radius_root(d, 0.0, &cold);
    // The solve stops when its error estimate for s is below 1e-12 s; the residual of the
    // overlap relation is then below 6^(1/3) g'(s) s 1e-12 (g' = 8 s^3 - 4/3): 1e-10 of
    // max(1, |delta / delta_C|) bounds it over this range.
    EXPECT_NEAR(jkr::overlap_ratio(s), d, 1e-10 * std::max(1.0, std::abs(d)));
    worst_cold = std::max(worst_cold, cold);
    // A sub-step later: the overlap moved by 1e-3 delta_C (a fast collision at 50 steps per
    // contact time moves it by ~0.05 of its range per step; dense suspensions far less).
    int warm = 0;
    const double s2 = jkr::solve_radius_root(d + 1e-3, s, &warm);
    EXPECT_NEAR(jkr::overlap_ratio(s2), d + 1e-3, 1e-10 * std::max(1.0, std::abs(d)));
    worst_warm = std::max(worst_warm, warm);
  }
  // Warm start: quadratic convergence from a guess 1e-3 off needs 2 steps plus the one that
  // shows the step is below tolerance.
  EXPECT_LE(worst_warm, 3);
  // Cold start from the upper bound: monotone Newton; near the double root at delta = -delta_C
  // the convergence is linear, hence more.
  EXPECT_LE(worst_cold, 40);
  // Just above the breaking point (the double root), still a root on the stable branch.
  const double s = jkr::solve_radius_root(-1.0 + 1e-12, 0.0);
  EXPECT_GE(s, jkr::kBreakRoot);
  EXPECT_NEAR(jkr::overlap_ratio(s), -1.0 + 1e-12, 1e-12);  // as above, g' ~ 0 here
}

// ---------------------------------------------------------------------------------------------
// The kernel

JkrContact jkr_model(double youngs = 2e7, double poisson = 0.0, double e = 0.5, double mu = 0.3) {
  dem::ContactParams p;
  p.youngs_modulus = youngs;  // with nu = 0: E* = E / 2 = 1e7 Pa, the worked numbers
  p.poisson_ratio = poisson;
  p.restitution = e;
  p.friction = mu;
  p.surface_energy = 0.05;
  p.critical_rolling_angle = 0.01;
  return JkrContact::from_params(p);
}

using dem_test::at_rest;

TEST(JkrKernel, NormalForceFollowsEq20) {
  const JkrContact model = jkr_model();
  ASSERT_NEAR(model.effective_modulus, 1e7, 1e-6);
  const double r = 2.5e-6, gamma = 0.05, m = 3.7e-13;
  const jkr::Scales sc = jkr::scales(r, 1e7, gamma);
  for (const double d : {-0.99, -0.4807, 0.0, 0.5, 1.2114, 3.0, 10.0}) {
    ContactHistory h;
    const dem::ContactLoad load = model(at_rest(d * sc.critical_overlap, r, gamma, m), 0.0, h);
    const double s = jkr::solve_radius_root(d, 0.0);
    // The kernel's force against the relations above: round-off (1e-12 of F_C).
    EXPECT_NEAR(load.normal_force.z(), sc.pull_off_force * jkr::force_ratio(s), 1e-12 * sc.pull_off_force)
        << "delta/delta_C = " << d;
    EXPECT_NEAR(h.contact_radius_root, s, 1e-12);  // kept for the warm start
    EXPECT_EQ(load.tangential_force, Vec3::Zero());
  }
  // Formation at delta = 0 snaps into tension -(8/9) F_C (a/a0 = (2/3)^(2/3)): round-off.
  ContactHistory h;
  const dem::ContactLoad load = model(at_rest(0.0, r, gamma, m), 0.0, h);
  EXPECT_NEAR(load.normal_force.z(), -8.0 / 9.0 * sc.pull_off_force, 1e-12 * sc.pull_off_force);
  // The model holds a formed contact down to delta = -delta_C (Marshall's breaking rule).
  EXPECT_NEAR(model.break_separation(r, gamma), sc.critical_overlap, 1e-15);
  EXPECT_EQ(model.break_separation(r, 0.0), 0.0);
}

TEST(JkrKernel, WithoutSurfaceEnergyItIsHertz) {
  const JkrContact model = jkr_model();
  const double r = 2.5e-6, m = 3.7e-13;
  for (const double delta : {1e-9, 3e-8, 2e-7}) {
    ContactHistory h;
    const dem::ContactLoad load = model(at_rest(delta, r, 0.0, m), 0.0, h);
    // Hertz (4/3) E* sqrt(R) delta^(3/2): the same product in another order, 1e-14 relative.
    const double hertz = 4.0 / 3.0 * 1e7 * std::sqrt(r) * std::pow(delta, 1.5);
    EXPECT_NEAR(load.normal_force.z(), hertz, 1e-14 * hertz);
    EXPECT_EQ(h.contact_radius_root, 0.0);            // no root solve without adhesion
    EXPECT_EQ(load.resistance_torque, Vec3::Zero());  // k_R = 4 F_C (a/a0)^1.5 = 0
  }
}

TEST(JkrKernel, SlidingTwistingRollingLimits) {
  const double mu = 0.3;
  const JkrContact model = jkr_model(2e7, 0.0, 0.5, mu);
  const double r = 2.5e-6, gamma = 0.05, m = 3.7e-13;
  const jkr::Scales sc = jkr::scales(r, 1e7, gamma);
  const double d = 3.0;  // loaded contact: F_ne > 0
  const double s = jkr::solve_radius_root(d, 0.0);
  const double a = s * s * sc.zero_load_radius;
  const double fne = sc.pull_off_force * jkr::force_ratio(s);
  const double limit = mu * std::abs(fne + 2 * sc.pull_off_force);
  const double kt = 8.0 * model.effective_shear_modulus * a, kq = 0.5 * kt * a * a;
  const double kr = 4.0 * sc.pull_off_force * s * s * s, xi_crit = 0.01 * r;
  const ContactKinematics c = at_rest(d * sc.critical_overlap, r, gamma, m);

  // Below the limits the springs give -k xi exactly (no velocity, dt = 0): round-off, 1e-12.
  ContactHistory h;
  h.tangential_displacement = Vec3(0.5 * limit / kt, 0, 0);
  h.twist_angle = 0.5 * (2.0 / 3.0) * a * limit / kq;
  h.rolling_displacement = Vec3(0, 0.5 * xi_crit, 0);
  dem::ContactLoad load = model(c, 0.0, h);
  EXPECT_NEAR(load.tangential_force.x(), -0.5 * limit, 1e-12 * limit);
  // Torque on this particle: twist -k_Q theta along n plus rolling k_R n x xi_R.
  const Vec3 rolling = kr * Vec3::UnitZ().cross(h.rolling_displacement);
  EXPECT_NEAR(load.resistance_torque.z(), -0.5 * (2.0 / 3.0) * a * limit, 1e-12 * a * limit);
  EXPECT_NEAR((load.resistance_torque - Vec3(0, 0, load.resistance_torque.z()) - rolling).norm(), 0.0,
              1e-12 * kr * xi_crit);
  EXPECT_NEAR(rolling.norm(), 0.5 * kr * xi_crit, 1e-12 * kr * xi_crit);

  // Above them: the loads sit at the limits and the springs are rescaled to carry them. This
  // call is warm-started from the first, so its contact radius differs from the cold solve's by
  // the solve tolerance (1e-12 in sqrt(a/a0), ~1e-11 in the loads): 1e-10 relative.
  h.tangential_displacement = Vec3(3.0 * limit / kt, 0, 0);
  h.twist_angle = -3.0 * (2.0 / 3.0) * a * limit / kq;
  h.rolling_displacement = Vec3(0, -4.0 * xi_crit, 0);
  load = model(c, 0.0, h);
  constexpr double tol = 1e-10;
  EXPECT_NEAR(load.tangential_force.norm(), limit, tol * limit);  // mu |F_ne + 2 F_C|
  EXPECT_NEAR(h.tangential_displacement.x(), limit / kt, tol * limit / kt);
  EXPECT_NEAR(load.resistance_torque.z(), (2.0 / 3.0) * a * limit, tol * a * limit);
  EXPECT_NEAR(h.twist_angle, -(2.0 / 3.0) * a * limit / kq, tol * a * limit / kq);
  EXPECT_NEAR(h.rolling_displacement.norm(), xi_crit, 1e-12 * xi_crit);  // M_r,crit = k_R xi_crit
  EXPECT_NEAR(std::hypot(load.resistance_torque.x(), load.resistance_torque.y()), kr * xi_crit, tol * kr * xi_crit);
}

TEST(JkrKernel, DashpotsAreTheNormalOneAndItsTwistingMoment) {
  // physics.md section 4: eta_N = alpha(e) sqrt(2 m* k_N) with k_N = (4/3) E* a at the current
  // contact radius (in tension too), eta_T = eta_N, eta_Q = eta_T a^2 / 2. With dt = 0 and a new
  // history the springs stay at 0, so each load is its dashpot alone (beside F_ne for the normal).
  const JkrContact model = jkr_model(2e7, 0.0, 0.5, 0.3);
  const double r = 2.5e-6, gamma = 0.05, m = 3.7e-13;
  const jkr::Scales sc = jkr::scales(r, 1e7, gamma);
  for (const double d : {-0.5, 1.2114, 3.0}) {  // tension, about zero load, compression
    const double s = jkr::solve_radius_root(d, 0.0);
    const double a = s * s * sc.zero_load_radius;
    const double eta = model.damping_alpha * std::sqrt(2 * m * (4.0 / 3.0) * 1e7 * a);
    ContactKinematics c = at_rest(d * sc.critical_overlap, r, gamma, m);
    // Slow enough that the sliding and twisting dashpots stay below their Coulomb limits.
    const double vn = -1e-4, vt = 1e-5, w = 1.0;
    c.normal_velocity = vn;
    c.relative_velocity = Vec3(vt, 0, vn);
    c.relative_angular_velocity = Vec3(0, 0, w);
    ContactHistory h;
    const dem::ContactLoad load = model(c, 0.0, h);
    const double fne = sc.pull_off_force * jkr::force_ratio(s);
    ASSERT_LT(eta * vt, 0.3 * std::abs(fne + 2 * sc.pull_off_force)) << "the test left the sliding regime";
    // Each against its closed form: round-off of the same products, 1e-12 relative.
    EXPECT_NEAR(load.normal_force.z(), fne - eta * vn, 1e-12 * sc.pull_off_force) << "delta/delta_C = " << d;
    EXPECT_NEAR(load.tangential_force.x(), -eta * vt, 1e-12 * eta * vt) << "delta/delta_C = " << d;
    EXPECT_NEAR(load.tangential_force.y(), 0.0, 1e-12 * eta * vt);
    EXPECT_NEAR(load.resistance_torque.z(), -0.5 * eta * a * a * w, 1e-12 * eta * a * a * w) << "delta/delta_C = " << d;
  }
}

TEST(JkrKernel, RollingVelocityIsMarshalls) {
  // v_R = -R* (omega_i - omega_j) x n: for n = e_z and omega_i - omega_j = w e_y, xi_R grows as
  // -R* w dt e_x and the torque on i, k_R n x xi_R = -k_R R* w dt e_y, opposes the relative spin.
  const JkrContact model = jkr_model();
  const double r = 2.5e-6, gamma = 0.05, dt = 1e-9, w = 100.0;
  const jkr::Scales sc = jkr::scales(r, 1e7, gamma);
  ContactKinematics c = at_rest(1.2114 * sc.critical_overlap, r, gamma, 3.7e-13);
  c.relative_angular_velocity = Vec3(0, w, 0);
  ContactHistory h;
  const dem::ContactLoad load = model(c, dt, h);
  EXPECT_NEAR(h.rolling_displacement.x(), -r * w * dt, 1e-15 * r * w * dt);  // round-off
  EXPECT_EQ(h.rolling_displacement.y(), 0.0);
  EXPECT_LT(load.resistance_torque.y(), 0.0);
  EXPECT_EQ(h.twist_angle, 0.0);  // no spin about n
}

// ---------------------------------------------------------------------------------------------
// Through DemSystem

// Particles of the worked numbers: radius 5 um (R* = 2.5 um for a pair, 5 um against a wall),
// density 1400 kg/m^3 (paper Table 4), E* = 1e7 Pa (E = 2e7, nu = 0), gamma = 0.05 J/m^2.
constexpr double kRadius = 5e-6, kDensity = 1400, kGamma = 0.05, kEStar = 1e7;
const double kMass = kDensity * 4.0 / 3.0 * kPi * kRadius * kRadius * kRadius;

DemSetup jkr_setup(double restitution, double friction, double substep, double gamma = kGamma) {
  DemSetup s;
  s.contact_model = "jkr";
  s.domain_lo = Vec3(0, 0, 0);
  s.domain_hi = Vec3(2e-4, 2e-4, 2e-4);
  s.contact.youngs_modulus = 2 * kEStar;
  s.contact.poisson_ratio = 0.0;
  s.contact.restitution = restitution;
  s.contact.friction = friction;
  s.contact.surface_energy = gamma;
  s.contact.critical_rolling_angle = 0.01;
  s.substep = substep;
  return s;
}

ParticleInit particle(std::int64_t id, const Vec3& x, const Vec3& v = Vec3::Zero()) {
  ParticleInit p;
  p.id = id;
  p.radius = kRadius;
  p.density = kDensity;
  p.position = x;
  p.velocity = v;
  return p;
}

PlaneWall floor_wall(bool adhesive = true) {
  PlaneWall w;
  w.point = Vec3(0, 0, 0);
  w.normal = Vec3(0, 0, 1);
  w.adhesive = adhesive;
  return w;
}

// Time scale of the normal contact at a = a0: sqrt(m* / k_N), k_N = (4/3) E* a0.
double normal_time(double reduced_mass, double r_eff, double gamma = kGamma) {
  const double a0 = jkr::scales(r_eff, kEStar, gamma).zero_load_radius;
  return std::sqrt(reduced_mass / (4.0 / 3.0 * kEStar * a0));
}

TEST(JkrSystem, PullOffForceOfABondedPairIsTheCriticalForce) {
  // A pair bonded at zero load (delta = 1.2114 delta_C) is pulled apart by equal and opposite
  // external forces rising slowly from 0; the contact breaks at Marshall's delta = -delta_C.
  const double r_eff = 0.5 * kRadius;
  const jkr::Scales sc = jkr::scales(r_eff, kEStar, kGamma);
  const double t_n = normal_time(0.5 * kMass, r_eff);
  DemSetup s = jkr_setup(0.5, 0.3, t_n / 50);
  DemSystem sys(s);
  const double delta0 = jkr::overlap_ratio(1.0) * sc.critical_overlap;
  const Vec3 centre(1e-4, 1e-4, 1e-4);
  sys.add_particle(particle(1, centre - Vec3(kRadius - 0.5 * delta0, 0, 0)));
  sys.add_particle(particle(2, centre + Vec3(kRadius - 0.5 * delta0, 0, 0)));
  sys.advance(0);
  ASSERT_EQ(sys.contact_count(), 1u);
  // Ramp F_C over 16000 normal time scales, so the pair follows the static branch and leaves
  // it only where the equilibrium ends (F = F_C at delta = -0.4807 delta_C).
  const double ramp_steps = 16000 * 50;
  double pulled_at = 0, max_tension = 0;
  for (int step = 1; step < 3 * ramp_steps; ++step) {
    const double f = sc.pull_off_force * step / ramp_steps;
    sys.set_external_loads({Vec3(-f, 0, 0), Vec3(f, 0, 0)}, {Vec3::Zero(), Vec3::Zero()});
    sys.advance(1);
    max_tension = std::max(max_tension, -sys.particles().contact_force[1].x());  // pull on 2
    if (sys.contact_count() == 0) {
      pulled_at = f;
      break;
    }
  }
  ASSERT_GT(pulled_at, 0.0) << "never separated";
  // 0.5 %, the brief's bound: the load needed is F_C; what is over it is the ramp during the
  // escape from the end of the branch to delta = -delta_C (observed +0.24 %; it falls as the
  // ramp time to the power -2/3, the escape from a saddle-node).
  EXPECT_NEAR(pulled_at, sc.pull_off_force, 0.005 * sc.pull_off_force);
  // The largest tension along the way is F_C (the pair escapes past the maximum; observed
  // +0.09 %, the dashpot during the escape): 0.5 %.
  EXPECT_NEAR(max_tension, sc.pull_off_force, 0.005 * sc.pull_off_force);
}

TEST(JkrSystem, DisplacementPullBreaksAtMinusCriticalOverlap) {
  // Particle 2 is moved away from a fixed particle 1 in steps of 1e-4 delta_C (positions set,
  // forces re-evaluated at rest): the contact holds until delta < -delta_C, and the tension
  // along the way peaks at F_C.
  const jkr::Scales sc = jkr::scales(0.5 * kRadius, kEStar, kGamma);
  DemSetup s = jkr_setup(0.5, 0.3, 1e-9);
  DemSystem sys(s);
  const double delta0 = jkr::overlap_ratio(1.0) * sc.critical_overlap;
  ParticleInit a = particle(1, Vec3(1e-4, 1e-4, 1e-4));
  a.motion = Motion::kFixed;
  sys.add_particle(a);
  sys.add_particle(particle(2, Vec3(1e-4 + 2 * kRadius - delta0, 1e-4, 1e-4)));
  const double increment = 1e-4 * sc.critical_overlap;
  double max_tension = 0, last_overlap = 0;
  for (int step = 0; step < 100000; ++step) {
    sys.mutable_particles().position[1].x() += increment;
    sys.advance(0);
    if (sys.contact_count() == 0) break;
    last_overlap = 2 * kRadius - (sys.particles().position[1] - sys.particles().position[0]).norm();
    max_tension = std::max(max_tension, -sys.particles().contact_force[1].x());
  }
  ASSERT_EQ(sys.contact_count(), 0u);
  // Held down to -delta_C: the last overlap in contact lies within one increment of it (and a
  // rounding of the 1e-4 m coordinates, 1e-20 m).
  EXPECT_LE(-last_overlap, sc.critical_overlap * (1 + 1e-12));
  EXPECT_GT(-last_overlap, sc.critical_overlap - 1.01 * increment);
  // Peak tension F_C, sampled every 1e-4 delta_C near a smooth maximum: 1e-6 relative.
  EXPECT_NEAR(max_tension, sc.pull_off_force, 1e-6 * sc.pull_off_force);
}

TEST(JkrSystem, WallDisplacementPullBreaksAtMinusCriticalOverlapOfTheSphere) {
  // As above against an adhesive wall: a sphere on a plane has R* = R (not the pair's R/2), so
  // it holds down to -delta_C(R) and its tension peaks at F_C(R) = 3 pi gamma R. With the pair's
  // R* these would be 2^(-1/3) and 1/2 of that.
  const jkr::Scales sc = jkr::scales(kRadius, kEStar, kGamma);
  DemSetup s = jkr_setup(0.5, 0.3, 1e-9);
  s.walls = {floor_wall()};
  DemSystem sys(s);
  const double delta0 = jkr::overlap_ratio(1.0) * sc.critical_overlap;
  sys.add_particle(particle(1, Vec3(1e-4, 1e-4, kRadius - delta0)));
  const double increment = 1e-4 * sc.critical_overlap;
  double max_tension = 0, last_overlap = 0;
  for (int step = 0; step < 100000; ++step) {
    sys.mutable_particles().position[0].z() += increment;
    sys.advance(0);
    if (sys.contact_count() == 0) break;
    last_overlap = kRadius - sys.particles().position[0].z();
    max_tension = std::max(max_tension, -sys.particles().contact_force[0].z());
  }
  ASSERT_EQ(sys.contact_count(), 0u);
  // Within one increment of -delta_C (and a rounding of the coordinate near 1e-5 m, 1e-21 m).
  EXPECT_LE(-last_overlap, sc.critical_overlap * (1 + 1e-12));
  EXPECT_GT(-last_overlap, sc.critical_overlap - 1.01 * increment);
  // Peak tension sampled every 1e-4 delta_C near a smooth maximum: 1e-6 relative, as above.
  EXPECT_NEAR(max_tension, 3 * kPi * kGamma * kRadius, 1e-6 * sc.pull_off_force);
  EXPECT_NEAR(sc.pull_off_force, 3 * kPi * kGamma * kRadius, 1e-12 * sc.pull_off_force);
}

// Head-on collision of a free pair at relative speed v0; returns the restitution (0 if they
// stay bonded).
double pair_restitution(double gamma, double e, double v0) {
  const double r_eff = 0.5 * kRadius;
  // Steps: 1/50 of the time scale at the largest contact radius the impact reaches.
  const double t_n = normal_time(0.5 * kMass, r_eff, std::max(gamma, kGamma));
  DemSetup s = jkr_setup(e, 0.3, t_n / 200, gamma);
  DemSystem sys(s);
  const Vec3 c(1e-4, 1e-4, 1e-4);
  const double half_gap = 0.25 * v0 * s.substep;
  sys.add_particle(particle(1, c - Vec3(kRadius + half_gap, 0, 0), Vec3(0.5 * v0, 0, 0)));
  sys.add_particle(particle(2, c + Vec3(kRadius + half_gap, 0, 0), Vec3(-0.5 * v0, 0, 0)));
  bool touched = false;
  for (int step = 0; step < 400000; ++step) {
    sys.advance(1);
    if (sys.contact_count() > 0) touched = true;
    if (touched && sys.contact_count() == 0) break;
  }
  EXPECT_TRUE(touched);
  if (sys.contact_count() > 0) return 0.0;
  return (sys.particles().velocity[1].x() - sys.particles().velocity[0].x()) / v0;
}

// Rebound of the Hertz contact with the dashpot eta = alpha sqrt(m* (4/3) E* a), by RK4 on the
// dimensionless ODE x'' = -x^(3/2) - alpha x^(1/4) x' with x(0) = 0, x'(0) = 1 (e does not
// depend on the speed for Hertz): an independent reference for gamma = 0. The model's
// sqrt(2 m* k_N) is alpha * sqrt(2) in this ODE.
double hertz_tsuji_restitution(double alpha) {
  double x = 0, v = 1;
  const double h = 1e-4;
  auto acc = [&](double xx, double vv) {
    return xx > 0 ? -(std::pow(xx, 1.5) + alpha * std::pow(xx, 0.25) * vv) : 0.0;
  };
  for (int k = 0; k < 10000000; ++k) {
    const double k1x = v, k1v = acc(x, v);
    const double k2x = v + 0.5 * h * k1v, k2v = acc(x + 0.5 * h * k1x, v + 0.5 * h * k1v);
    const double k3x = v + 0.5 * h * k2v, k3v = acc(x + 0.5 * h * k2x, v + 0.5 * h * k2v);
    const double k4x = v + h * k3v, k4v = acc(x + h * k3x, v + h * k3v);
    x += h / 6 * (k1x + 2 * k2x + 2 * k3x + k4x);
    v += h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v);
    if (x <= 0 && k > 100) break;
  }
  return -v;
}

TEST(JkrSystem, AdhesionLowersTheRestitution) {
  const double e = 0.6, v0 = 6.0;  // fast enough to rebound against the adhesion
  const double without = pair_restitution(0.0, e, v0);
  const double with = pair_restitution(kGamma, e, v0);
  // gamma = 0 is Hertz with the Tsuji dashpot: the ODE reference, 1 % (a step of 1/200 of the
  // contact time scale; the force and damping start from zero, no onset jump). Without the
  // factor 2 under the root it would be 0.699 (see jkr_contact.hpp).
  EXPECT_NEAR(hertz_tsuji_restitution(dem::tsuji_alpha(e)), 0.699, 0.001);
  const double reference = hertz_tsuji_restitution(std::sqrt(2.0) * dem::tsuji_alpha(e));
  EXPECT_NEAR(reference, e, 0.005 * e);  // the fit's own accuracy: 0.5 %
  EXPECT_NEAR(without, reference, 0.01 * reference);
  for (double ei : {0.1, 0.3, 0.9})
    EXPECT_NEAR(hertz_tsuji_restitution(std::sqrt(2.0) * dem::tsuji_alpha(ei)), ei, 0.005 * ei + 1e-3) << ei;
  // Adhesion takes the work of the hysteresis loop: lower, still a rebound at this speed.
  EXPECT_LT(with, without - 0.05);
  EXPECT_GT(with, 0.0);
  // Slow enough and the pair stays bonded.
  EXPECT_EQ(pair_restitution(kGamma, e, 0.05), 0.0);
}

TEST(JkrSystem, StaysOnAnAdhesiveWallAndReboundsFromANonAdhesiveOne) {
  const double t_n = normal_time(kMass, kRadius);
  const double v0 = 0.05;  // well below the sticking speed against this wall
  for (const bool adhesive : {true, false}) {
    DemSetup s = jkr_setup(0.5, 0.3, t_n / 50);
    s.walls = {floor_wall(adhesive)};
    DemSystem sys(s);
    sys.add_particle(particle(1, Vec3(1e-4, 1e-4, kRadius + 0.5 * v0 * s.substep), Vec3(0, 0, -v0)));
    bool touched = false;
    for (int step = 0; step < 20000; ++step) {
      sys.advance(1);
      if (sys.contact_count() > 0) touched = true;
    }
    ASSERT_TRUE(touched);
    if (adhesive) {
      // Captured: in contact at the zero-load overlap 1.2114 delta_C, at rest (the oscillation
      // has decayed by exp(-400 zeta) over 20000 steps): 1e-6 relative.
      EXPECT_EQ(sys.contact_count(), 1u);
      const double delta0 = jkr::overlap_ratio(1.0) * jkr::scales(kRadius, kEStar, kGamma).critical_overlap;
      EXPECT_NEAR(kRadius - sys.particles().position[0].z(), delta0, 1e-6 * delta0);
    } else {
      // A Hertz contact: rebounds and flies off.
      EXPECT_EQ(sys.contact_count(), 0u);
      EXPECT_GT(sys.particles().velocity[0].z(), 0.3 * v0);
    }
  }
}

TEST(JkrSystem, WallSurfaceEnergyOverridesTheParticles) {
  // A wall with gamma = 0.2 J/m^2 (particles 0.05): the particle settles at the zero-load
  // overlap of the wall's gamma (1e-6 relative, decayed oscillation as above).
  const double gamma_wall = 0.2;
  const double t_n = normal_time(kMass, kRadius, gamma_wall);
  DemSetup s = jkr_setup(0.5, 0.3, t_n / 50);
  PlaneWall w = floor_wall();
  w.surface_energy = gamma_wall;
  s.walls = {w};
  DemSystem sys(s);
  sys.add_particle(particle(1, Vec3(1e-4, 1e-4, kRadius - 1e-9)));
  sys.advance(20000);
  ASSERT_EQ(sys.contact_count(), 1u);
  const double delta0 = jkr::overlap_ratio(1.0) * jkr::scales(kRadius, kEStar, gamma_wall).critical_overlap;
  EXPECT_NEAR(kRadius - sys.particles().position[0].z(), delta0, 1e-6 * delta0);
}

// A particle bonded to an adhesive floor at zero load (no gravity), step 1e-9 s (the fastest
// mode, the tangential spring with the spin, has sqrt(m / (3.5 k_T)) = 8e-8 s).
struct OnFloor {
  DemSystem sys;
  jkr::Scales sc;
  double a0;
};

OnFloor bonded_to_floor(double mu) {
  DemSetup s = jkr_setup(0.5, mu, 1e-9);
  s.walls = {floor_wall()};
  const jkr::Scales sc = jkr::scales(kRadius, kEStar, kGamma);
  DemSystem sys(s);
  const double delta0 = jkr::overlap_ratio(1.0) * sc.critical_overlap;
  sys.add_particle(particle(1, Vec3(1e-4, 1e-4, kRadius - delta0)));
  return {std::move(sys), sc, sc.zero_load_radius};
}

// Ramps the loads up linearly over `ramp` steps (slowly, so that the springs do not overshoot),
// then holds them for `hold` steps.
void ramp_and_hold(DemSystem& sys, const Vec3& force, const Vec3& torque, int ramp, int hold) {
  for (int step = 1; step <= ramp; step += 10) {
    const double f = static_cast<double>(step) / ramp;
    sys.set_external_loads({f * force}, {f * torque});
    sys.advance(10);
  }
  sys.set_external_loads({force}, {torque});
  sys.advance(hold);
}

TEST(JkrSystem, SlidingHoldsBelowTheLimitAndSlipsAbove) {
  // At zero load F_ne = 0: the sliding limit is mu |F_ne + 2 F_C| = 2 mu F_C. The push acts at
  // the height of the contact (force plus torque -r f e_y), so nothing rolls.
  const double mu = 0.3;
  for (const double fraction : {0.9, 1.1}) {
    OnFloor c = bonded_to_floor(mu);
    const double limit = 2 * mu * c.sc.pull_off_force;
    const double f = fraction * limit;
    const Vec3 force(f, 0, 0), torque(0, -kRadius * f, 0);
    ramp_and_hold(c.sys, force, torque, 20000, 5000);
    const Vec3 x1 = c.sys.particles().position[0];
    const double v1 = c.sys.particles().velocity[0].x();
    const int steps = 20000;
    c.sys.advance(steps);
    const double t = steps * c.sys.setup().substep;
    if (fraction < 1) {
      // Stuck: a contact that holds can only move the sphere within the range of its springs,
      // the sliding spring at its limit (limit / k_T) plus the rolling spring (xi_crit = 0.01 R*):
      // the rolling mode, which has no dashpot (physics.md: M_r = -k_R xi_R), rings on
      // (observed +-1.5e-9 m, a twentieth of that range). Slipping moves it without bound.
      const double kt = c.sys.setup().contact.youngs_modulus * c.a0;  // 8 G* a0, G* = E/8 (nu = 0)
      EXPECT_LT((c.sys.particles().position[0] - x1).norm(), limit / kt + 0.01 * kRadius);
      EXPECT_EQ(c.sys.contact_count(), 1u);
    } else {
      // Slipping: a = (f - 2 mu F_C) / m; 1 % (the spring's ringing on the limit).
      const double a = (c.sys.particles().velocity[0].x() - v1) / t;
      EXPECT_NEAR(a, (f - limit) / kMass, 0.01 * (f - limit) / kMass);
    }
  }
}

TEST(JkrSystem, TwistingHoldsBelowTheLimitAndSlipsAbove) {
  // Torque about the normal; limit (2/3) a mu |F_ne + 2 F_C| = (4/3) a0 mu F_C at zero load.
  const double mu = 0.3;
  const double inertia = 0.4 * kMass * kRadius * kRadius;
  for (const double fraction : {0.9, 1.1}) {
    OnFloor c = bonded_to_floor(mu);
    const double limit = (2.0 / 3.0) * c.a0 * mu * 2 * c.sc.pull_off_force;
    const double torque = fraction * limit;
    ramp_and_hold(c.sys, Vec3::Zero(), Vec3(0, 0, torque), 20000, 5000);
    const double w1 = c.sys.particles().angular_velocity[0].z();
    const int steps = 20000;
    c.sys.advance(steps);
    const double t = steps * c.sys.setup().substep;
    const double w2 = c.sys.particles().angular_velocity[0].z();
    if (fraction < 1) {
      // Held: the spin left is the decayed ringing, below 1e-3 of what slipping at 10 % over
      // the limit would reach in the same time.
      EXPECT_LT(std::abs(w2), 1e-3 * 0.1 * limit / inertia * t);
    } else {
      // Slipping: d(omega)/dt = (M - M_crit) / I; 1 % as for sliding.
      EXPECT_NEAR((w2 - w1) / t, (torque - limit) / inertia, 0.01 * (torque - limit) / inertia);
    }
  }
}

TEST(JkrSystem, RollingHoldsBelowTheLimitAndRollsAbove) {
  // A torque about e_y (no force): the rolling spring k_R = 4 F_C at a = a0 carries up to
  // M_r,crit = k_R xi_crit with xi_crit = 0.01 rad * R* (R* = r against a wall). Above it the
  // sphere rolls without slipping (the friction needed is far below 2 mu F_C):
  // d(omega)/dt = (M - M_crit) / (I + m r^2).
  const double mu = 0.3;
  const double rolling_inertia = 1.4 * kMass * kRadius * kRadius;
  for (const double fraction : {0.9, 1.1}) {
    OnFloor c = bonded_to_floor(mu);
    const double limit = 4 * c.sc.pull_off_force * 0.01 * kRadius;
    const double torque = fraction * limit;
    // The rolling spring has no dashpot: a slow ramp (many rolling periods, 7e-7 s each) keeps
    // its ringing small.
    ramp_and_hold(c.sys, Vec3::Zero(), Vec3(0, torque, 0), 200000, 5000);
    const double x1 = c.sys.particles().position[0].x();
    const double w1 = c.sys.particles().angular_velocity[0].y();
    const int steps = 20000;
    c.sys.advance(steps);
    const double t = steps * c.sys.setup().substep;
    const double w2 = c.sys.particles().angular_velocity[0].y();
    if (fraction < 1) {
      // Held: the centre stays within the spring's range (it rolls by at most xi_crit = 5e-8 m
      // from where the spring is relaxed), where rolling at 10 % over the limit would take it
      // by 0.5 r alpha t^2.
      EXPECT_LT(std::abs(c.sys.particles().position[0].x() - x1), 0.01 * kRadius);
      EXPECT_LT(std::abs(w2) * t * kRadius, 0.01 * kRadius);
    } else {
      EXPECT_NEAR((w2 - w1) / t, (torque - limit) / rolling_inertia,
                  0.02 * (torque - limit) / rolling_inertia);  // 2 %: the spring rings undamped
      EXPECT_EQ(c.sys.contact_count(), 1u);
    }
  }
}

// A bonded pair (zero-load overlap) drifting along x at 0.2 m/s, particle 10 at x10, loaded by
// external loads that stretch all three springs to 30 % of their limits and have no net force or
// moment on the pair: shear forces +-f_s along y applied at the contact point (force plus torque
// r f_s e_z on each), twisting torques +-M_t about the normal e_x, rolling torques +-M_r about e_z.
DemSystem drifting_bonded_pair(bool periodic, double x10, double length) {
  const double r_eff = 0.5 * kRadius;
  const jkr::Scales sc = jkr::scales(r_eff, kEStar, kGamma);
  const double mu = 0.3;
  DemSetup s = jkr_setup(0.5, mu, 1e-9);
  s.domain_hi = Vec3(length, 1e-4, 1e-4);
  s.periodic = {periodic, false, false};
  DemSystem sys(s);
  const double delta0 = jkr::overlap_ratio(1.0) * sc.critical_overlap;
  const Vec3 drift(0.2, 0, 0);
  double x20 = x10 + 2 * kRadius - delta0;
  x20 -= length * std::floor(x20 / length);
  sys.add_particle(particle(10, Vec3(x10, 5e-5, 5e-5), drift));
  sys.add_particle(particle(20, Vec3(x20, 5e-5, 5e-5), drift));
  const double sliding = mu * 2 * sc.pull_off_force;  // limits at zero load
  const double twisting = (2.0 / 3.0) * sc.zero_load_radius * sliding;
  const double rolling = 4 * sc.pull_off_force * 0.01 * r_eff;
  const double fs = 0.3 * sliding, mt = 0.3 * twisting, mr = 0.3 * rolling;
  sys.set_external_loads({Vec3(0, fs, 0), Vec3(0, -fs, 0)},
                         {Vec3(mt, 0, kRadius * fs + mr), Vec3(-mt, 0, kRadius * fs - mr)});
  return sys;
}

TEST(JkrSystem, SpringsSurviveAPeriodicCrossing) {
  // Periodic box of 100 um: particle 10 starts 6 um below the boundary, wraps at ~3e4 steps;
  // the reference is the same pair in the interior of a large non-periodic box.
  const double length = 1e-4;
  DemSystem across = drifting_bonded_pair(true, length - 6e-6, length);
  DemSystem interior = drifting_bonded_pair(false, 5e-4, 1e-3);
  bool wrapped = false;
  double max_force_difference = 0, max_torque_difference = 0, max_force = 0, max_torque = 0;
  double twist_share = 0, tangential_share = 0;
  for (int step = 0; step < 60000; ++step) {
    const double x_before = across.particles().position[0].x();
    across.advance(1);
    interior.advance(1);
    ASSERT_EQ(across.contact_count(), 1u) << "step " << step;
    ASSERT_EQ(interior.contact_count(), 1u);
    if (across.particles().position[0].x() < x_before) {
      wrapped = true;
      twist_share = std::abs(across.particles().contact_torque[0].x());
      tangential_share = std::abs(across.particles().contact_force[0].y());
    }
    for (int i = 0; i < 2; ++i) {
      max_force_difference = std::max(
          max_force_difference, (across.particles().contact_force[i] - interior.particles().contact_force[i]).norm());
      max_torque_difference =
          std::max(max_torque_difference,
                   (across.particles().contact_torque[i] - interior.particles().contact_torque[i]).norm());
      max_force = std::max(max_force, interior.particles().contact_force[i].norm());
      max_torque = std::max(max_torque, interior.particles().contact_torque[i].norm());
    }
  }
  EXPECT_TRUE(wrapped);
  // The twisting spring (torque along the normal e_x) and the sliding spring carry real shares
  // when it wraps (the rolling one enters the torque about e_z).
  EXPECT_GT(twist_share, 0.05 * max_torque);
  EXPECT_GT(tangential_share, 0.05 * max_force);
  // Same arithmetic except coordinates shifted by a period. The positions are rounded at
  // different magnitudes (1e-4 m against 5e-4 m) every step, up to 1e-16 |x| = 6e-20 m; over
  // 6e4 steps at most 4e-15 m, k_N times that is 2.5e-7 of the forces (observed 5e-10: the
  // roundings largely cancel). A lost history would differ by the springs' 30 % share: 1e-6.
  EXPECT_LT(max_force_difference, 1e-6 * max_force);
  EXPECT_LT(max_torque_difference, 1e-6 * max_torque);
}

TEST(JkrSystem, HistorySurvivesReorderingOfParticles) {
  // As DemHistory.SurvivesReorderingOfParticles for the linear model: reversing the particle
  // arrays swaps the roles in the pair; the sliding spring changes sign, the twisting and
  // rolling springs do not. Forces and torques must be the same up to round-off (1e-12).
  auto make = [] { return drifting_bonded_pair(false, 5e-4, 1e-3); };
  DemSystem a = make(), b = make();
  a.advance(3000);
  b.advance(3000);
  a.mutable_particles();
  dem::Particles& p = b.mutable_particles();
  dem_test::reverse_particles(p);
  a.advance(500);
  b.advance(500);
  for (int i = 0; i < 2; ++i) {
    const Vec3 fa = a.particles().contact_force[i], fb = b.particles().contact_force[1 - i];
    const Vec3 ta = a.particles().contact_torque[i], tb = b.particles().contact_torque[1 - i];
    EXPECT_LT((fa - fb).norm(), 1e-12 * fa.norm());
    EXPECT_LT((ta - tb).norm(), 1e-12 * ta.norm());
    EXPECT_GT(std::abs(ta.x()), 0.05 * ta.norm());  // the twist spring carries a share
  }
}

TEST(JkrSystem, EnergyDoesNotIncreaseInAnAdhesiveCollision) {
  // K + elastic (the JKR work since formation) over a bonding collision may only fall (dashpots,
  // breaking). Two integration errors allow a small rise: the jump of the force to -(8/9) F_C at
  // formation, which velocity Verlet integrates to first order (an energy error up to the jump
  // times the distance moved in one step, (8/9) F_C v0 dt), and afterwards the shadow-energy
  // ripple, O((w dt)^2) = 4e-3 of the contact energy (F_C delta_C) at 100 steps per time scale.
  const double t_n = normal_time(0.5 * kMass, 0.5 * kRadius);
  const jkr::Scales sc = jkr::scales(0.5 * kRadius, kEStar, kGamma);
  DemSetup s = jkr_setup(0.8, 0.3, t_n / 100);
  DemSystem sys(s);
  const double v0 = 0.3;
  sys.add_particle(particle(1, Vec3(1e-4 - kRadius - 1e-9, 1e-4, 1e-4), Vec3(0.5 * v0, 0.01, 0)));
  sys.add_particle(particle(2, Vec3(1e-4 + kRadius + 1e-9, 1e-4, 1e-4), Vec3(-0.5 * v0, 0, 0)));
  sys.advance(0);
  const double e0 = sys.kinetic_energy() + sys.elastic_energy();
  double energy = e0, formation_increase = 0, worst_increase = 0;
  bool touched = false;
  for (int step = 0; step < 20000; ++step) {
    sys.advance(1);
    const double now = sys.kinetic_energy() + sys.elastic_energy();
    if (!touched && sys.contact_count() > 0) {
      touched = true;
      formation_increase = now - energy;
    } else {
      worst_increase = std::max(worst_increase, now - energy);
    }
    energy = now;
  }
  ASSERT_TRUE(touched);
  EXPECT_EQ(sys.contact_count(), 1u);  // bonded: the adhesion energy exceeds the kinetic one
  EXPECT_LT(formation_increase, 8.0 / 9.0 * sc.pull_off_force * v0 * s.substep);
  EXPECT_LT(worst_increase, 4e-3 * sc.pull_off_force * sc.critical_overlap);
  EXPECT_LT(energy, e0);
}

}  // namespace
