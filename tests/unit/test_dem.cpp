// Unit tests of the DEM library (dem_server/include/dem/dem.hpp) against closed forms.
// Every tolerance states why it has its size.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <random>
#include <set>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "dem/dem.hpp"
#include "dem_test_helpers.hpp"

namespace {

using dem::DemSetup;
using dem::DemSystem;
using dem::Motion;
using dem::ParticleInit;
using dem::PlaneWall;
using dem::Vec3;

constexpr double kPi = std::numbers::pi;

using dem_test::make_particle;
using dem_test::sphere_mass;

DemSetup base_setup(double k_n, double restitution, double friction, double substep) {
  DemSetup s;
  s.domain_lo = Vec3(0, 0, 0);
  s.domain_hi = Vec3(1, 1, 1);
  s.contact.normal_stiffness = k_n;
  s.contact.restitution = restitution;
  s.contact.friction = friction;
  s.substep = substep;
  return s;
}

PlaneWall wall(const Vec3& point, const Vec3& normal) {
  PlaneWall w;
  w.point = point;
  w.normal = normal;
  return w;
}

// ---------------------------------------------------------------------------------------------
// Free flight

TEST(DemFreeFlight, FreeFallAndConstantLoadsAreExact) {
  DemSetup s = base_setup(1e3, 0.5, 0.5, 1e-4);
  s.gravity = Vec3(0.3, -1.2, -9.81);
  DemSystem sys(s);
  const Vec3 x0(0.5, 0.5, 0.9), v0(0.1, -0.2, 0.3), w0(1.0, -2.0, 3.0);
  ParticleInit a = make_particle(1, 1e-3, 2500, x0, v0);
  a.angular_velocity = w0;
  sys.add_particle(a);
  sys.add_particle(make_particle(2, 1e-3, 2500, Vec3(0.2, 0.5, 0.9), v0));
  const double m = sys.particles().mass[1], inertia = sys.particles().inertia[1];
  const Vec3 force(1e-4, 2e-4, -3e-4), torque(1e-9, -2e-9, 5e-10);
  sys.set_external_loads({Vec3::Zero(), force}, {Vec3::Zero(), torque});

  const int steps = 1000;
  sys.advance(steps);
  const double t = steps * s.substep;
  // Velocity Verlet is exact for a constant force; what is left is round-off, ~steps * eps
  // relative (1e-13), hence 1e-12.
  const Vec3 x_free = x0 + v0 * t + 0.5 * s.gravity * t * t;
  EXPECT_LT((sys.particles().position[0] - x_free).norm(), 1e-12 * x_free.norm());
  EXPECT_LT((sys.particles().velocity[0] - (v0 + s.gravity * t)).norm(), 1e-12 * 10.0);
  EXPECT_LT((sys.particles().angular_velocity[0] - w0).norm(), 1e-12 * w0.norm());

  const Vec3 acc = s.gravity + force / m;
  const Vec3 x_loaded = Vec3(0.2, 0.5, 0.9) + v0 * t + 0.5 * acc * t * t;
  EXPECT_LT((sys.particles().position[1] - x_loaded).norm(), 1e-12 * x_loaded.norm());
  const Vec3 w_loaded = torque / inertia * t;  // I = 2/5 m r^2
  EXPECT_LT((sys.particles().angular_velocity[1] - w_loaded).norm(), 1e-12 * w_loaded.norm());
  EXPECT_NEAR(inertia, 0.4 * m * 1e-6, 1e-15 * inertia);
  EXPECT_EQ(sys.substep_count(), steps);
}

TEST(DemFreeFlight, BuoyancyCancelsGravityAtEqualDensity) {
  DemSetup s = base_setup(1e3, 0.5, 0.5, 1e-4);
  s.gravity = Vec3(0, 0, -9.81);
  s.fluid_density = 1000;
  DemSystem sys(s);
  const Vec3 x0(0.5, 0.5, 0.5), x1(0.2, 0.5, 0.5);
  sys.add_particle(make_particle(1, 1e-3, 1000, x0));  // neutrally buoyant
  sys.add_particle(make_particle(2, 1e-3, 4000, x1));  // (rho_p - rho_f) V g = 3/4 of its weight
  sys.advance(1000);
  const double t = 0.1;
  // (rho_f V) / (rho_p V) is the same floating-point product twice: exactly zero net force.
  EXPECT_EQ(sys.particles().velocity[0], Vec3::Zero());
  EXPECT_EQ(sys.particles().position[0], x0);
  // a = (1 - rho_f / rho_p) g, exact up to round-off (Verlet is exact for a constant force).
  const Vec3 a = 0.75 * s.gravity;
  EXPECT_LT((sys.particles().velocity[1] - a * t).norm(), 1e-12 * (a * t).norm());
  EXPECT_LT((sys.particles().position[1] - (x1 + 0.5 * a * t * t)).norm(), 1e-12);
  EXPECT_NEAR(sys.potential_energy(),
              -(sphere_mass(1e-3, 4000) - sphere_mass(1e-3, 1000)) * s.gravity.dot(sys.particles().position[1]),
              1e-12 * std::abs(sys.potential_energy()));
}

// ---------------------------------------------------------------------------------------------
// Normal contact: restitution and momentum

// Rebound of a sphere from a wall, no gravity, step 1/steps_per_contact of the contact time
// pi sqrt(m/k). The sphere first touches the wall `onset` of a step after a step boundary.
double wall_rebound_restitution(double e, double onset = 0.5, int steps_per_contact = 50) {
  const double r = 1e-3, rho = 2500, k = 1e3, v0 = 0.1;
  const double m = sphere_mass(r, rho);
  const double contact_time = kPi * DemSystem::contact_time_scale(m, k);
  DemSetup s = base_setup(k, e, 0.5, contact_time / steps_per_contact);
  s.walls.push_back(wall(Vec3(0, 0, 0), Vec3(0, 0, 1)));
  DemSystem sys(s);
  const double z0 = r + onset * v0 * s.substep;
  sys.add_particle(make_particle(1, r, rho, Vec3(0.5, 0.5, z0), Vec3(0, 0, -v0)));
  bool touched = false;
  for (int step = 0; step < 100000; ++step) {
    sys.advance(1);
    if (sys.contact_count() > 0) touched = true;
    if (touched && sys.contact_count() == 0) break;
  }
  EXPECT_TRUE(touched);
  EXPECT_EQ(sys.contact_count(), 0u);
  return sys.particles().velocity[0].z() / v0;
}

TEST(DemNormalContact, WallReboundHasRequestedRestitution) {
  for (const double e : {0.9, 0.5, 0.2}) {
    // 1 % (the required accuracy at a step of 1/50 of the contact time). Contact starts
    // mid-step: Eq. 19's dashpot force jumps to eta v0 at first touch, and the trapezoidal
    // impulse of velocity Verlet integrates a jump at mid-step exactly; what is left is
    // second order (observed -0.4 % for e = 0.2).
    EXPECT_NEAR(wall_rebound_restitution(e), e, 0.01 * e) << "e = " << e;
  }
  EXPECT_NEAR(wall_rebound_restitution(1.0), 1.0, 1e-3);  // undamped: elastic up to O(dt^2)
}

// Wall contacts come from a list of (particle, wall) slots rebuilt with the Verlet list (near
// the wall at the build, within the skin's reach). A sphere flying at a wall from 60 starting
// gaps between 0 and 3 skins (the skin is R / 5; 7 % of a skin per sub-step, so the list is
// rebuilt every 8 sub-steps at different gaps): in the first sub-step that ends overlapping, the
// wall already pushes it back. Exact: the force is k delta + eta v > 0 from the first overlap.
TEST(DemNormalContact, WallIsFeltFromTheFirstOverlapWhateverTheListAge) {
  const double r = 1e-3, rho = 2500, k = 1e3, v0 = 0.1, skin = 0.2 * r;
  DemSetup s = base_setup(k, 0.5, 0.5, 0.07 * skin / v0);
  s.walls.push_back(wall(Vec3(0, 0, 0), Vec3(0, 0, 1)));
  for (int start = 0; start < 60; ++start) {
    const double gap0 = 3 * skin * (start + 0.5) / 60;
    DemSystem sys(s);
    sys.add_particle(make_particle(1, r, rho, Vec3(0.5, 0.5, r + gap0), Vec3(0, 0, -v0)));
    int substeps = 0;
    while (sys.particles().position[0].z() >= r && substeps < 1000) {
      sys.advance(1);
      ++substeps;
    }
    ASSERT_LT(sys.particles().position[0].z(), r) << "gap " << gap0 << ": never reached the wall";
    EXPECT_GT(sys.particles().contact_force[0].z(), 0.0)
        << "gap " << gap0 / skin << " skins: overlapping after " << substeps << " sub-steps, no wall force";
  }
}

// A wall tilted towards a periodic axis (normal (1, 0, 1) / sqrt 2, x periodic): a sphere that
// wraps across x = L meets it at once, with no list rebuild in between (it moved less than half
// a skin since the last one). The first sub-step after the wrap must already feel the wall.
TEST(DemNormalContact, TiltedWallIsFeltRightAfterAPeriodicWrap) {
  const double r = 1e-3, rho = 2500, k = 1e3, v0 = 0.1, skin = 0.2 * r;
  DemSetup s = base_setup(k, 0.5, 0.5, 0.07 * skin / v0);
  s.periodic = {true, false, false};
  const Vec3 normal = Vec3(1, 0, 1).normalized();
  s.walls.push_back(wall(Vec3(0, 0, 0), normal));
  DemSystem sys(s);
  const double z = 1.2e-3;  // after the wrap the gap (x + z) / sqrt 2 - r is negative
  sys.add_particle(make_particle(1, r, rho, Vec3(1.0 - 0.5e-4, 0.5, z), Vec3(v0, 0, 0)));
  int substeps = 0;
  while (sys.particles().position[0].x() > 0.5 && substeps < 100) {
    EXPECT_EQ(sys.particles().contact_force[0].norm(), 0.0) << "before the wrap";
    sys.advance(1);
    ++substeps;
  }
  const Vec3 x = sys.particles().position[0];
  ASSERT_LT(x.x(), 0.5) << "wrapped";
  ASSERT_LT(x.dot(normal) - r, 0.0) << "overlapping the wall after the wrap";
  EXPECT_GT(sys.particles().contact_force[0].dot(normal), 0.0) << "the wall pushes from the first sub-step";
}

TEST(DemNormalContact, ReboundErrorForArbitraryOnsetIsFirstOrder) {
  // At another onset phase the trapezoidal impulse of the dashpot jump is off by up to
  // eta v0 dt / 2, i.e. |de / e| <= zeta omega_0 dt (4.6 % for e = 0.2 at 1/50, where zeta = 0.73):
  // a first-order error of the model's discontinuous force, not of the integrator. Check that
  // it is that size and halves with the step.
  const double e = 0.2;
  double worst50 = 0, worst100 = 0;
  for (const double onset : {0.01, 0.25, 0.75, 0.99}) {
    worst50 = std::max(worst50, std::abs(wall_rebound_restitution(e, onset, 50) / e - 1));
    worst100 = std::max(worst100, std::abs(wall_rebound_restitution(e, onset, 100) / e - 1));
  }
  EXPECT_LT(worst50, 0.06);            // zeta omega_0 dt = 0.046 plus the second-order part
  EXPECT_GT(worst50 / worst100, 1.7);  // first order: ratio 2, less the second-order part
  EXPECT_LT(worst50 / worst100, 2.3);
}

TEST(DemNormalContact, HeadOnPairConservesMomentumAndShowsRestitution) {
  const double k = 1e3, e = 0.5;
  const double r1 = 1e-3, r2 = 0.6e-3, rho = 2500;
  const double m1 = sphere_mass(r1, rho), m2 = sphere_mass(r2, rho);
  const double reduced = m1 * m2 / (m1 + m2);
  DemSetup s = base_setup(k, e, 0.3, kPi * DemSystem::contact_time_scale(reduced, k) / 50);
  DemSystem sys(s);
  const Vec3 v1(0.08, 0.01, 0), v2(-0.12, 0.01, 0);              // also a common transverse drift
  const double half_gap = 0.25 * (v1.x() - v2.x()) * s.substep;  // first touch at mid-step
  sys.add_particle(make_particle(1, r1, rho, Vec3(0.5 - r1 - half_gap, 0.5, 0.5), v1));
  sys.add_particle(make_particle(2, r2, rho, Vec3(0.5 + r2 + half_gap, 0.5, 0.5), v2));
  const Vec3 p0 = m1 * v1 + m2 * v2;
  bool touched = false;
  double max_momentum_error = 0;
  for (int step = 0; step < 100000; ++step) {
    sys.advance(1);
    const Vec3 p = m1 * sys.particles().velocity[0] + m2 * sys.particles().velocity[1];
    max_momentum_error = std::max(max_momentum_error, (p - p0).norm());
    if (sys.contact_count() > 0) touched = true;
    if (touched && sys.contact_count() == 0) break;
  }
  ASSERT_TRUE(touched);
  // Equal and opposite contact forces: momentum changes by round-off only (1e-12 relative).
  EXPECT_LT(max_momentum_error, 1e-12 * (m1 * v1.norm() + m2 * v2.norm()));
  const double approach = v1.x() - v2.x();
  const double separation = sys.particles().velocity[1].x() - sys.particles().velocity[0].x();
  EXPECT_NEAR(separation / approach, e, 0.01 * e);  // 1 %, mid-step onset: as for the wall
  // No tangential relative motion: the transverse drift is untouched (round-off).
  EXPECT_NEAR(sys.particles().velocity[0].y(), 0.01, 1e-14);
}

// An oblique collision of unequal spheres with friction, from rest in spin. Each step the pair's
// tangential force F_t turns sphere i by the torque r_i n x F_t about its centre (lever arm: its
// own radius), so I_1 w_1 / r_1 = I_2 w_2 / r_2 at every step. The pair's total angular momentum
// (orbital about the origin plus spin) then changes only by delta n x F_t per unit time: the lever
// arms add up to r_1 + r_2, the centres lie r_1 + r_2 - delta apart. Swapped radii in the torques
// break the first identity by (r_1 / r_2)^2; a torque of the wrong sign changes the angular
// momentum by 2 (r_1 + r_2) |J_t| instead of at most delta |J|.
TEST(DemTangentialContact, ObliqueUnequalPairSpinsByItsLeverArmsAndKeepsAngularMomentum) {
  const double k = 1e3, e = 0.5, mu = 0.3;
  const double r1 = 1e-3, r2 = 0.6e-3, rho = 2500;
  const double m1 = sphere_mass(r1, rho), m2 = sphere_mass(r2, rho);
  const double reduced = m1 * m2 / (m1 + m2);
  DemSetup s = base_setup(k, e, mu, kPi * DemSystem::contact_time_scale(reduced, k) / 50);
  DemSystem sys(s);
  // Impact parameter half the sum of the radii (30 degrees), and a drift along z so that the
  // tangential force has components out of the collision plane as well.
  const double gap = 1e-5;
  const Vec3 v1(0.1, 0, 0.02), v2(-0.1, 0, 0);
  sys.add_particle(make_particle(1, r1, rho, Vec3(0.5, 0.5, 0.5), v1));
  sys.add_particle(make_particle(2, r2, rho, Vec3(0.5 + r1 + r2 + gap, 0.5 + 0.5 * (r1 + r2), 0.5), v2));
  const Vec3 origin(0.5, 0.5, 0.5);
  auto angular_momentum = [&] {
    const auto& p = sys.particles();
    Vec3 l = Vec3::Zero();
    for (int i = 0; i < 2; ++i)
      l += p.mass[i] * (p.position[i] - origin).cross(p.velocity[i]) + p.inertia[i] * p.angular_velocity[i];
    return l;
  };
  const Vec3 l0 = angular_momentum();
  bool touched = false;
  double max_overlap = 0, impulse_path = 0, worst_ratio_error = 0;
  Vec3 previous_v1 = v1;
  for (int step = 0; step < 100000; ++step) {
    sys.advance(1);
    const auto& p = sys.particles();
    max_overlap = std::max(max_overlap, r1 + r2 - (p.position[1] - p.position[0]).norm());
    impulse_path += m1 * (p.velocity[0] - previous_v1).norm();  // >= the sum of |F| dt on sphere 1
    previous_v1 = p.velocity[0];
    const Vec3 a = p.inertia[0] * p.angular_velocity[0] / r1, b = p.inertia[1] * p.angular_velocity[1] / r2;
    worst_ratio_error = std::max(worst_ratio_error, (a - b).norm());
    if (sys.contact_count() > 0) touched = true;
    if (touched && sys.contact_count() == 0) break;
  }
  ASSERT_TRUE(touched);
  ASSERT_GT(max_overlap, 0.0);
  const auto& p = sys.particles();
  const double spin = (p.inertia[0] * p.angular_velocity[0] / r1).norm();  // the tangential impulse |n x J_t|
  // Friction acted: the spin impulse is a sizeable part of the momentum exchanged (16 % of the
  // impulse path here; the floor asserted is 1 %).
  ASSERT_GT(spin, 0.01 * impulse_path);
  // The same n x F_t dt enters both spins at every step: equal to round-off (1e-12 of the impulse).
  EXPECT_LT(worst_ratio_error, 1e-12 * impulse_path);
  // |Delta L| <= sum of delta |F_t| dt <= max overlap x the impulse path of sphere 1, plus round-off.
  EXPECT_LT((angular_momentum() - l0).norm(), max_overlap * impulse_path + 1e-12 * l0.norm());
  // For scale: a spin torque of the wrong sign would change L by about 2 (r1 + r2) spin.
  EXPECT_LT(max_overlap * impulse_path, 0.1 * 2 * (r1 + r2) * spin);
}

// The contact point moves with the spin of each sphere times its own radius: spinning the larger
// sphere of a pressed pair slips the contact by r_1 w, spinning the smaller one by r_2 w. Below the
// Coulomb limit the tangential force is the dashpot's eta_T v_t plus the spring's k_T sum v_t dt,
// both proportional to that slip, so the sideways momentum either spin gives the pair in the
// first steps is in the ratio r_1 / r_2 (nothing else differs between the two runs to first
// order). The test above does not see this: there both spheres start without spin.
TEST(DemTangentialContact, SpinOfEitherSphereSlipsTheContactByItsOwnRadius) {
  const double k = 1e3, mu = 0.5;
  const double r1 = 1e-3, r2 = 0.5e-3, rho = 2500;
  const double m1 = sphere_mass(r1, rho), m2 = sphere_mass(r2, rho);
  const double reduced = m1 * m2 / (m1 + m2);
  const double overlap = 1e-6;  // pressed: the Coulomb limit mu k overlap is 5e-4 N
  auto sideways_momentum = [&](int spinning) {
    DemSetup s = base_setup(k, 0.5, mu, kPi * DemSystem::contact_time_scale(reduced, k) / 50);
    DemSystem sys(s);
    ParticleInit a = make_particle(1, r1, rho, Vec3(0.5, 0.5, 0.5));
    ParticleInit b = make_particle(2, r2, rho, Vec3(0.5 + r1 + r2 - overlap, 0.5, 0.5));
    (spinning == 0 ? a : b).angular_velocity = Vec3(0, 0, 10);  // rad/s about z: slip along y
    sys.add_particle(a);
    sys.add_particle(b);
    sys.advance(3);
    return m2 * sys.particles().velocity[1].y();
  };
  const double p1 = sideways_momentum(0), p2 = sideways_momentum(1);
  ASSERT_NE(p2, 0.0);
  // Inside the Coulomb limit: at the larger slip, 10 rad/s x 1e-3 m = 1e-2 m/s, the dashpot gives
  // eta_T v_t = 1.5-2e-4 N (eta_T = eta_N, 0.015-0.02 N s/m at e = 0.5) and the spring after three
  // steps of 2.1e-6 s k_T x 6.4e-8 m = 1.8e-5 N. The ratio is r_1 / r_2 = 2 up to the spins' own
  // change, which feeds back into the slip only at second order over three steps: measured
  // 1.3e-12 off; 1e-6 leaves room for another compiler's round-off. Radii swapped in the contact
  // velocity give 1/2.
  EXPECT_NEAR(p1 / p2, r1 / r2, 1e-6 * r1 / r2);
}

// Frame indifference of the tangential spring: a pressed pair whose spring is loaded, then turned
// as one rigid body about the line of centres (both spheres spinning at W about n, which moves
// no point of the contact), carries its tangential force along: after a quarter turn the force
// is the first one turned by 90 degrees about the spin axis. The spring is turned each step by
// the contact frame's rotation, the mean spin of the two spheres about n (a factor 1 instead of
// 1/2 turns it twice as far, the opposite sign the other way).
TEST(DemTangentialContact, SpringTurnsWithAPairSpinningAboutItsNormal) {
  const double k = 1e3, r = 1e-3, overlap = 1e-5;
  // Restitution 1: no dashpots (with the heavy sphere below the reduced mass is 4e4 kg, and a
  // dashpot would hold the spring at the Coulomb limit).
  DemSetup s = base_setup(k, 1.0, 0.5, 1e-6);
  DemSystem sys(s);
  // Two held particles do not interact, so sphere 1 is free but heavy (4e4 kg): over the test
  // the loads (1e-2 N normal, 3e-6 N tangential) move it by 1e-10 m and change its spin by parts
  // in 1e10, and its contact moves by 1e-13 m against the spring's 1e-8 m.
  ParticleInit a = make_particle(1, r, 1e13, Vec3(0.5, 0.5, 0.5));
  ParticleInit b = make_particle(2, r, 2500, Vec3(0.5 + 2 * r - overlap, 0.5, 0.5), Vec3(0, 1e-3, 0));
  b.motion = Motion::kPrescribed;  // held to its given motion
  sys.add_particle(a);
  sys.add_particle(b);
  sys.advance(10);  // sphere 2 slides 1e-8 m along y: k_T xi = 2.9e-6 N, below mu k delta = 5e-3 N
  ASSERT_EQ(sys.contact_count(), 1u);
  auto& p = sys.mutable_particles();
  const Vec3 n = (p.position[0] - p.position[1]).normalized();
  const double w = 100.0;  // rad/s
  p.velocity[1] = Vec3::Zero();
  p.angular_velocity[0] = p.angular_velocity[1] = w * n;
  sys.advance(0);
  auto tangential = [&] {
    const Vec3 f = sys.particles().contact_force[0];
    return Vec3(f - f.dot(n) * n);
  };
  const Vec3 before = tangential();
  ASSERT_GT(before.norm(), 0.0);
  const int steps = 15708;  // w steps dt = 1.5708: a quarter turn
  sys.advance(steps);
  const double turn = w * steps * s.substep;
  const Vec3 expected = std::cos(turn) * before + std::sin(turn) * n.cross(before);
  // The turn is applied exactly each step (cos and sin); what sphere 1's motion adds to the
  // spring is 1e-5 of it at most (above; measured 3e-6): 1e-4 relative. The wrong turns are off
  // by 1.4 |F_t|.
  EXPECT_NEAR((tangential() - expected).norm(), 0.0, 1e-4 * before.norm());
}

TEST(DemNormalContact, FixedParticleStaysAndActsAsObstacle) {
  const double k = 1e3, e = 0.5, r = 1e-3, rho = 2500, v0 = 0.1;
  const double m = sphere_mass(r, rho);
  DemSetup s = base_setup(k, e, 0.3, kPi * DemSystem::contact_time_scale(m, k) / 50);
  DemSystem sys(s);
  const Vec3 fixed_at(0.5, 0.5, 0.5);
  ParticleInit fixed = make_particle(7, r, rho, fixed_at, Vec3(1, 2, 3));
  fixed.angular_velocity = Vec3(4, 5, 6);
  fixed.motion = Motion::kFixed;
  sys.add_particle(fixed);
  sys.add_particle(make_particle(8, r, rho, fixed_at + Vec3(0, 0, 2 * r + 0.5 * v0 * s.substep),
                                 Vec3(0, 0, -v0)));  // first touch at mid-step
  sys.set_external_loads({Vec3(1, 1, 1), Vec3::Zero()}, {Vec3(1, 1, 1), Vec3::Zero()});
  bool touched = false;
  for (int step = 0; step < 100000; ++step) {
    sys.advance(1);
    if (sys.contact_count() > 0) touched = true;
    if (touched && sys.contact_count() == 0) break;
  }
  ASSERT_TRUE(touched);
  EXPECT_EQ(sys.particles().position[0], fixed_at);  // exactly: never integrated
  EXPECT_EQ(sys.particles().velocity[0], Vec3::Zero());
  EXPECT_EQ(sys.particles().angular_velocity[0], Vec3::Zero());
  // A fixed partner acts like a wall (m* = m of the free sphere): same 1 % as the wall rebound.
  EXPECT_NEAR(sys.particles().velocity[1].z() / v0, e, 0.01 * e);
}

// ---------------------------------------------------------------------------------------------
// Order of the integrator

// Sphere resting on a wall under gravity, undamped (e = 1): z(t) = z_eq + A cos(w t) while it
// stays in contact, w = sqrt(k/m), z_eq = r - m g / k. Returns the largest position error over
// three periods, sampled at the times of the coarsest step.
double oscillation_error(int steps_per_period) {
  const double r = 1e-3, rho = 2500, k = 1e3, g = 9.81;
  const double m = sphere_mass(r, rho);
  const double w = std::sqrt(k / m), period = 2 * kPi / w;
  DemSetup s = base_setup(k, 1.0, 0.5, period / steps_per_period);
  s.gravity = Vec3(0, 0, -g);
  s.walls.push_back(wall(Vec3(0, 0, 0), Vec3(0, 0, 1)));
  DemSystem sys(s);
  const double z_eq = r - m * g / k, amplitude = 0.5 * m * g / k;  // never leaves the wall
  sys.add_particle(make_particle(1, r, rho, Vec3(0.5, 0.5, z_eq + amplitude)));
  const int sample_every = steps_per_period / 20;
  double max_error = 0;
  for (int step = sample_every; step <= 3 * steps_per_period; step += sample_every) {
    sys.advance(sample_every);
    const double t = step * s.substep;
    const double exact = z_eq + amplitude * std::cos(w * t);
    max_error = std::max(max_error, std::abs(sys.particles().position[0].z() - exact));
  }
  return max_error;
}

TEST(DemIntegrator, SecondOrderInTime) {
  const double e40 = oscillation_error(40), e80 = oscillation_error(80), e160 = oscillation_error(160);
  const double order_coarse = std::log2(e40 / e80), order_fine = std::log2(e80 / e160);
  // Velocity Verlet is second order: halving the step divides the error by 4 (order 2); the
  // range 1.8-2.2 allows for the higher-order terms at these resolutions.
  EXPECT_GT(order_coarse, 1.8);
  EXPECT_LT(order_coarse, 2.2);
  EXPECT_GT(order_fine, 1.8);
  EXPECT_LT(order_fine, 2.2);
}

// ---------------------------------------------------------------------------------------------
// Tangential contact: sticking, sliding, rolling

struct SlidingCase {
  DemSystem sys;
  double m, r, mu, g;
};

// A sphere resting on the floor z = 0 in static equilibrium (overlap m g / k).
SlidingCase sphere_on_floor() {
  const double r = 1e-3, rho = 2500, k = 1e4, g = 9.81, mu = 0.4;
  const double m = sphere_mass(r, rho);
  DemSetup s = base_setup(k, 0.5, mu, 0.2 * DemSystem::contact_time_scale(m, k));
  s.gravity = Vec3(0, 0, -g);
  s.walls.push_back(wall(Vec3(0, 0, 0), Vec3(0, 0, 1)));
  DemSystem sys(s);
  sys.add_particle(make_particle(1, r, rho, Vec3(0.1, 0.5, r - m * g / k)));
  return {std::move(sys), m, r, mu, g};
}

TEST(DemTangentialContact, StaysStuckBelowCoulombLimit) {
  SlidingCase c = sphere_on_floor();
  const double f = 0.5 * c.mu * c.m * c.g;
  // The push acts at the height of the contact point (force at the centre plus the torque
  // -r e_z x ... = -r f e_y), so static friction balances force and torque and nothing rolls.
  c.sys.set_external_loads({Vec3(f, 0, 0)}, {Vec3(0, -c.r * f, 0)});
  const double kt = (2.0 / 7.0) * c.sys.setup().contact.normal_stiffness;
  c.sys.advance(2000);  // 2000 steps of 0.2 sqrt(m/k): ~60 periods, transients decayed
  const Vec3 settled = c.sys.particles().position[0];
  c.sys.advance(2000);
  const double creep = (c.sys.particles().position[0] - settled).norm();
  // Sticking: once settled it does not move. The static spring deflection is f/k_T; 1e-6 of it
  // bounds what is left of the decayed transients.
  EXPECT_LT(creep, 1e-6 * f / kt);
  EXPECT_LT((settled.x() - 0.1), 2.0 * f / kt);  // it moved by the order of the spring deflection
  EXPECT_LT(c.sys.particles().angular_velocity[0].norm() * c.r, 1e-9);
}

TEST(DemTangentialContact, SlidesAboveCoulombLimitWithKineticFriction) {
  SlidingCase c = sphere_on_floor();
  const double f = 2.0 * c.mu * c.m * c.g;
  c.sys.set_external_loads({Vec3(f, 0, 0)}, {Vec3(0, -c.r * f, 0)});  // push at contact height
  c.sys.advance(500);                                                 // slip established
  const double v1 = c.sys.particles().velocity[0].x();
  const std::int64_t steps = 2000;
  c.sys.advance(steps);
  const double a = (c.sys.particles().velocity[0].x() - v1) / (steps * c.sys.setup().substep);
  // Sliding: the friction force is mu N with N = m g, so a = (f - mu m g) / m exactly; 1 % is
  // the brief's bound (the remaining normal oscillation perturbs N slightly).
  EXPECT_NEAR(a, (f - c.mu * c.m * c.g) / c.m, 0.01 * c.mu * c.g);
}

TEST(DemTangentialContact, RollsWithoutSlipBelowThreeAndAHalfMuN) {
  SlidingCase c = sphere_on_floor();
  // Force at the centre, rotation free: rolling without slip needs the friction 2f/7 <= mu N.
  const double f = 2.0 * c.mu * c.m * c.g;
  c.sys.set_external_loads({Vec3(f, 0, 0)}, {Vec3::Zero()});
  c.sys.advance(500);
  const double v1 = c.sys.particles().velocity[0].x();
  const double w1 = c.sys.particles().angular_velocity[0].y();
  const std::int64_t steps = 3000;
  c.sys.advance(steps);
  const double t = steps * c.sys.setup().substep;
  const double a = (c.sys.particles().velocity[0].x() - v1) / t;
  const double alpha = (c.sys.particles().angular_velocity[0].y() - w1) / t;
  // Rolling: a = f / (m + I / r^2) = 5 f / (7 m), alpha = a / r; 1 % as above (the tangential
  // spring oscillates about its static stretch).
  EXPECT_NEAR(a, 5.0 * f / (7.0 * c.m), 0.01 * 5.0 * f / (7.0 * c.m));
  EXPECT_NEAR(alpha * c.r, a, 0.01 * a);
}

TEST(DemTangentialContact, RollsWithSlipAboveThreeAndAHalfMuN) {
  SlidingCase c = sphere_on_floor();
  const double f = 5.0 * c.mu * c.m * c.g;  // > 3.5 mu N: the contact point keeps slipping
  c.sys.set_external_loads({Vec3(f, 0, 0)}, {Vec3::Zero()});
  c.sys.advance(500);
  const double v1 = c.sys.particles().velocity[0].x();
  const double w1 = c.sys.particles().angular_velocity[0].y();
  const std::int64_t steps = 2000;
  c.sys.advance(steps);
  const double t = steps * c.sys.setup().substep;
  const double a = (c.sys.particles().velocity[0].x() - v1) / t;
  const double alpha = (c.sys.particles().angular_velocity[0].y() - w1) / t;
  // Kinetic friction mu N at the contact point: a = (f - mu m g)/m and, from the torque
  // r mu m g about the centre, alpha = 5 mu g / (2 r); 1 % as above.
  const double mu_g = c.mu * c.g;
  EXPECT_NEAR(a, (f / c.m - mu_g), 0.01 * (f / c.m - mu_g));
  EXPECT_NEAR(alpha, 2.5 * mu_g / c.r, 0.01 * 2.5 * mu_g / c.r);
}

// ---------------------------------------------------------------------------------------------
// Periodic boundaries

// An oblique collision along x (approach 0.02 m/s, shear 0.02 m/s along y) of a pair drifting
// at 0.2 m/s along +x; particle 10 starts at x10, particle 20 touches it at x10 + 2r (wrapped
// into a periodic box). The contact lasts ~ pi sqrt(m*/k) = 0.23 ms = 32 steps, long enough for
// the tangential spring to build up.
constexpr double kPairStiffness = 1e3, kPairRadius = 1e-3, kPairDrift = 0.2;
DemSystem oblique_pair(bool periodic, double x10) {
  const double r = kPairRadius, rho = 2500, k = kPairStiffness;
  const double m = sphere_mass(r, rho);
  DemSetup s = base_setup(k, 0.5, 0.3, 0.1 * DemSystem::contact_time_scale(m / 2, k));
  s.domain_hi = Vec3(periodic ? 0.01 : 1.0, 0.01, 0.01);
  s.periodic = {periodic, false, false};
  DemSystem sys(s);
  const Vec3 drift(kPairDrift, 0, 0), half_relative(0.01, 0.01, 0);
  const double x20 = x10 + 2 * r + 1e-9;
  sys.add_particle(make_particle(10, r, rho, Vec3(x10, 5e-3, 5e-3), drift + half_relative));
  sys.add_particle(make_particle(
      20, r, rho, Vec3(x20 - s.domain_hi.x() * std::floor(x20 / s.domain_hi.x()), 5e-3, 5e-3), drift - half_relative));
  return sys;
}

TEST(DemPeriodic, PairAcrossBoundaryFeelsInteriorForceAndKeepsHistory) {
  // Periodic box [0, 10 mm): the pair straddles the boundary from the start (minimum image)
  // and particle 10 wraps half-way through the contact (0.2 m/s * 0.115 ms = 23 um). The
  // reference is the same collision in the interior of a large non-periodic box.
  const double length = 0.01;
  DemSystem across = oblique_pair(true, length - 23e-6);
  DemSystem interior = oblique_pair(false, 0.5);
  EXPECT_LT(across.particles().position[1].x(), 2.1e-3);  // wrapped into [lo, hi)
  bool wrapped_in_contact = false, touched = false;
  double max_force_difference = 0, max_force = 0, tangential_at_wrap = 0;
  for (int step = 0; step < 200; ++step) {
    const double x_before = across.particles().position[0].x();
    across.advance(1);
    interior.advance(1);
    ASSERT_EQ(across.contact_count(), interior.contact_count()) << "step " << step;
    if (across.contact_count() > 0) touched = true;
    if (across.particles().position[0].x() < x_before && across.contact_count() > 0) {
      wrapped_in_contact = true;
      tangential_at_wrap = std::abs(across.particles().contact_force[0].y());
    }
    for (int i = 0; i < 2; ++i) {
      max_force_difference = std::max(
          max_force_difference, (across.particles().contact_force[i] - interior.particles().contact_force[i]).norm());
      max_force = std::max(max_force, interior.particles().contact_force[i].norm());
    }
  }
  EXPECT_TRUE(touched);
  EXPECT_TRUE(wrapped_in_contact);
  EXPECT_EQ(across.contact_count(), 0u);  // the collision is over
  // The tangential spring carries a real share of the load when particle 10 wraps, so a lost
  // history would show in the force difference.
  EXPECT_GT(tangential_at_wrap, 0.05 * max_force);
  // Same arithmetic except coordinates shifted by a period: differences are round-off of
  // 1e-2 m coordinates against micrometre overlaps (~1e-18 m / 1e-5 m): 1e-9 is generous.
  EXPECT_LT(max_force_difference, 1e-9 * max_force);
  for (int i = 0; i < 2; ++i) {
    EXPECT_LT((across.particles().velocity[i] - interior.particles().velocity[i]).norm(), 1e-9 * kPairDrift);
    EXPECT_LT((across.particles().angular_velocity[i] - interior.particles().angular_velocity[i]).norm(),
              1e-9 * kPairDrift / kPairRadius);
  }
}

// ---------------------------------------------------------------------------------------------
// Linked cells against brute force

struct Box {
  Vec3 hi;
  std::array<bool, 3> periodic;
};

void expect_cells_match_brute_force(const Box& box, int n, double r_max, unsigned seed) {
  DemSetup s = base_setup(1e3, 0.5, 0.5, 1e-6);
  s.domain_hi = box.hi;
  s.periodic = box.periodic;
  DemSystem sys(s);
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  for (int i = 0; i < n; ++i) {
    const Vec3 x(unit(rng) * box.hi.x(), unit(rng) * box.hi.y(), unit(rng) * box.hi.z());
    sys.add_particle(make_particle(1000 + 7 * i, r_max * (0.5 + 0.5 * unit(rng)), 2500, x));
  }
  sys.advance(0);  // evaluates contacts at the given positions

  const dem::Particles& p = sys.particles();
  std::vector<std::pair<std::int64_t, std::int64_t>> brute;
  for (int i = 0; i < n; ++i) {
    for (int j = i + 1; j < n; ++j) {
      Vec3 d = p.position[i] - p.position[j];
      for (int a = 0; a < 3; ++a) {
        if (box.periodic[a]) d[a] -= box.hi[a] * std::round(d[a] / box.hi[a]);
      }
      const double reach = p.radius[i] + p.radius[j];
      if (d.squaredNorm() < reach * reach) brute.emplace_back(p.id[i], p.id[j]);
    }
  }
  std::sort(brute.begin(), brute.end());
  const auto found = sys.contact_pairs();
  EXPECT_GT(brute.size(), 0u);
  EXPECT_EQ(found, brute) << "box " << box.hi.transpose();
  EXPECT_EQ(sys.contact_count(), brute.size());  // no walls
}

TEST(DemNeighbourSearch, LinkedCellsMatchBruteForce) {
  const double r = 1e-3;
  // Two cells along periodic axes (where -1 and +1 wrap to the same cell), one along a
  // non-periodic axis, three along another periodic one, then a larger mixed box.
  expect_cells_match_brute_force({Vec3(4.5e-3, 4.5e-3, 4.5e-3), {true, true, true}}, 40, r, 1);
  expect_cells_match_brute_force({Vec3(6.5e-3, 3e-3, 4.2e-3), {true, false, true}}, 40, r, 2);
  expect_cells_match_brute_force({Vec3(3e-3, 1.5e-3, 1.9e-3), {false, false, false}}, 20, r, 3);
  expect_cells_match_brute_force({Vec3(2e-2, 2.1e-2, 1.3e-2), {true, true, false}}, 800, r, 4);
  expect_cells_match_brute_force({Vec3(2e-2, 2.1e-2, 1.3e-2), {false, true, true}}, 800, r, 5);
}

// ---------------------------------------------------------------------------------------------
// Packing: energy and overlap

TEST(DemPacking, PouredSpheresComeToRestWithSmallOverlap) {
  // 300 spheres (r = 1 mm, 2500 kg/m^3) on a 4 x 4 lattice with 0.1 mm gaps and random offsets
  // of up to 0.05 mm, 19 layers 0.2 mm apart, collapse under gravity into a 8.4 mm x 8.4 mm box
  // (friction 0.5, restitution 0.3). k_N = 2000 N/m: the weight of a column of 19 spheres,
  // 2e-3 N, compresses a contact by 1e-6 m = 0.1 % of r. Step 0.2 sqrt(m*/k_N).
  // The box is narrow on purpose: the linear model has no rolling or twisting resistance, so a
  // sphere left alone on the floor would roll or spin for ever without dissipating.
  const double r = 1e-3, rho = 2500, k = 2000, g = 9.81, side = 8.4e-3, pitch = 2.1e-3;
  const double m = sphere_mass(r, rho);
  DemSetup s = base_setup(k, 0.3, 0.5, 0.2 * DemSystem::contact_time_scale(m / 2, k));
  s.domain_hi = Vec3(side, side, 0.06);
  s.gravity = Vec3(0, 0, -g);
  s.walls = {wall(Vec3(0, 0, 0), Vec3(0, 0, 1)), wall(Vec3(0, 0, 0), Vec3(1, 0, 0)),
             wall(Vec3(side, 0, 0), Vec3(-1, 0, 0)), wall(Vec3(0, 0, 0), Vec3(0, 1, 0)),
             wall(Vec3(0, side, 0), Vec3(0, -1, 0))};
  DemSystem sys(s);
  std::mt19937_64 rng(42);
  std::uniform_real_distribution<double> jitter(-5e-5, 5e-5);
  const int count = 300;
  for (int i = 0; i < count; ++i) {
    const int layer = i / 16, col = i % 4, row = (i / 4) % 4;
    const Vec3 x(0.5 * pitch + pitch * col + jitter(rng), 0.5 * pitch + pitch * row + jitter(rng),
                 1.2e-3 + 2.2e-3 * layer);
    sys.add_particle(make_particle(i, r, rho, x));
  }
  sys.advance(0);
  auto total_energy = [&] { return sys.kinetic_energy() + sys.potential_energy() + sys.elastic_energy(); };
  double energy = total_energy();
  const double initial_energy = energy;
  const double energy_scale = count * m * g * r;  // potential energy of all dropping by r
  double worst_increase = 0;
  const int sample_every = 200, samples = 150;  // 30000 steps = 0.3 s
  for (int k_sample = 0; k_sample < samples; ++k_sample) {
    sys.advance(sample_every);
    const double now = total_energy();
    worst_increase = std::max(worst_increase, now - energy);
    energy = now;
  }
  // Non-increasing energy: gravity and springs conserve, dashpots and friction dissipate. The
  // sampled sum is not exactly monotone: velocity Verlet conserves a shadow energy, whose
  // difference from K + U + elastic oscillates with an amplitude of order (w dt)^2 = 0.04 of the
  // energy in the contact springs, and the tangential spring is turned with the contact each
  // step. Observed increases stay below 1e-7 of the scale; 1e-4 of it is far below the energy
  // dissipated (~10 x scale) and fails on any systematic energy gain.
  EXPECT_LT(worst_increase, 1e-4 * energy_scale);
  EXPECT_GT(initial_energy - energy, 1.0 * energy_scale);  // the packing did collapse
  // At rest. The linear model has no rolling or twisting resistance (Eqs. 22-23 come with the
  // JKR model), so a sphere spinning about the near-vertical normals of the column it sits in
  // costs nothing: such spins are the one undamped mode left (observed up to 1e-4 of the scale,
  // taken slowly from the settling column, not from nowhere: the total energy does not rise).
  // Translation has no such mode: 1e-5 of the scale (observed 4e-7, a mean speed ~ 1e-4 m/s).
  double translational = 0;
  for (int i = 0; i < count; ++i) {
    translational += 0.5 * sys.particles().mass[i] * sys.particles().velocity[i].squaredNorm();
  }
  EXPECT_LT(translational, 1e-5 * energy_scale);
  EXPECT_LT(sys.kinetic_energy(), 1e-3 * energy_scale);
  // Overlap below 1 % of r (0.46 % observed where the column presses on the floor).
  EXPECT_LT(sys.max_overlap_ratio(), 0.01);
  EXPECT_GT(sys.contact_count(), static_cast<std::size_t>(count));  // a packing, not a gas
  for (const Vec3& x : sys.particles().position) {
    EXPECT_GT(x.z(), 0.99 * r);
    EXPECT_LT(x.z(), 0.05);
  }
}

// ---------------------------------------------------------------------------------------------
// Determinism and copies

TEST(DemDeterminism, RunsAndCopiesAreBitIdentical) {
  auto make = [] {
    DemSetup s = base_setup(500, 0.4, 0.5, 2e-6);
    s.domain_hi = Vec3(6e-3, 6e-3, 6e-3);
    s.periodic = {true, true, false};
    s.gravity = Vec3(0, 0, -9.81);
    s.walls = {wall(Vec3(0, 0, 0), Vec3(0, 0, 1))};
    DemSystem sys(s);
    std::mt19937_64 rng(7);
    std::uniform_real_distribution<double> unit(-1.0, 1.0);
    int id = 0;  // a 5 x 5 x 5 lattice with 0.2 mm gaps and random velocities of ~0.2 m/s
    for (int x = 0; x < 5; ++x) {
      for (int y = 0; y < 5; ++y) {
        for (int z = 0; z < 5; ++z) {
          sys.add_particle(make_particle(id++, 5e-4, 2500,
                                         Vec3(0.6e-3 + 1.2e-3 * x, 0.6e-3 + 1.2e-3 * y, 0.6e-3 + 1.2e-3 * z),
                                         Vec3(unit(rng), unit(rng), unit(rng)) * 0.2));
        }
      }
    }
    return sys;
  };
  DemSystem a = make(), b = make();
  a.advance(1000);
  b.advance(1000);
  DemSystem c = a;  // deep copy, contact history included
  a.advance(800);
  b.advance(800);
  c.advance(800);
  EXPECT_GT(a.contact_count(), 0u);
  EXPECT_EQ(a.particles().position, b.particles().position);
  EXPECT_EQ(a.particles().angular_velocity, b.particles().angular_velocity);
  EXPECT_EQ(a.particles().position, c.particles().position);
  EXPECT_EQ(a.particles().velocity, c.particles().velocity);
}

TEST(DemHistory, SurvivesReorderingOfParticles) {
  // The tangential history is keyed by ids: reversing the particle arrays through
  // mutable_particles() in the middle of a collision must not change it.
  auto make = [] { return oblique_pair(false, 0.5); };
  DemSystem a = make(), b = make();
  a.advance(12);
  b.advance(12);
  ASSERT_EQ(a.contact_count(), 1u);
  a.mutable_particles();  // the forces are re-evaluated at the restart in both
  dem::Particles& p = b.mutable_particles();
  dem_test::reverse_particles(p);
  a.advance(8);
  b.advance(8);
  ASSERT_EQ(b.contact_count(), 1u);
  // The reversed pair computes the same contact with the partners' roles swapped (normal and
  // history negated, which is exact): equal up to round-off, 1e-12 relative.
  for (int i = 0; i < 2; ++i) {
    const Vec3 fa = a.particles().contact_force[i], fb = b.particles().contact_force[1 - i];
    EXPECT_LT((fa - fb).norm(), 1e-12 * fa.norm());
    // The tangential spring carries a real share, so a lost history would show.
    EXPECT_GT(std::abs(fa.y()), 0.05 * fa.norm());
  }
}

// ---------------------------------------------------------------------------------------------
// Validation

using dem_test::expect_invalid;

DemSetup with_substep(DemSetup s, double substep) {
  s.substep = substep;
  return s;
}

TEST(DemValidation, BadInputThrowsNamingTheParameter) {
  const DemSetup good = base_setup(1e3, 0.5, 0.5, 1e-5);
  auto with = [&](auto change) {
    DemSetup s = good;
    change(s);
    return s;
  };
  expect_invalid([&] { DemSystem(with([](DemSetup& s) { s.substep = 0; })); }, "substep must be > 0 s");
  expect_invalid([&] { DemSystem(with([](DemSetup& s) { s.substep = -1; })); }, "substep");
  expect_invalid([&] { DemSystem(with([](DemSetup& s) { s.domain_hi.y() = 0; })); },
                 "domain_hi.y must be > domain_lo.y");
  expect_invalid([&] { DemSystem(with([](DemSetup& s) { s.contact.restitution = 0; })); },
                 "restitution must be in (0, 1]");
  expect_invalid([&] { DemSystem(with([](DemSetup& s) { s.contact.restitution = 1.5; })); },
                 "restitution must be in (0, 1]");
  expect_invalid([&] { DemSystem(with([](DemSetup& s) { s.contact.normal_stiffness = 0; })); },
                 "normal_stiffness must be > 0 N/m");
  expect_invalid([&] { DemSystem(with([](DemSetup& s) { s.contact.tangential_stiffness = -1; })); },
                 "tangential_stiffness must be >= 0");
  expect_invalid([&] { DemSystem(with([](DemSetup& s) { s.contact.friction = -0.1; })); }, "friction must be >= 0");
  expect_invalid([&] { DemSystem(with([](DemSetup& s) { s.fluid_density = -1; })); }, "fluid_density must be >= 0");
  expect_invalid([&] { DemSystem(with([](DemSetup& s) { s.walls.push_back(wall(Vec3::Zero(), Vec3::Zero())); })); },
                 "walls[0]: normal");

  DemSetup periodic = good;
  periodic.periodic = {false, true, false};
  periodic.domain_hi = Vec3(1, 0.01, 1);
  DemSystem sys(periodic);
  expect_invalid([&] { sys.add_particle(make_particle(3, 0, 2500, Vec3(0.5, 0.005, 0.5))); },
                 "particle 3: radius must be > 0");
  expect_invalid([&] { sys.add_particle(make_particle(3, 1e-3, -1, Vec3(0.5, 0.005, 0.5))); },
                 "particle 3: density must be > 0");
  expect_invalid([&] { sys.add_particle(make_particle(4, 1e-3, 2500, Vec3(1.5, 0.005, 0.5))); },
                 "particle 4: position.x must be in [0, 1]");
  expect_invalid([&] { sys.add_particle(make_particle(5, 3e-3, 2500, Vec3(0.5, 0.005, 0.5))); },
                 "particle 5: radius must be <= 1/4 of the periodic domain length along y");
  sys.add_particle(make_particle(6, 1e-3, 2500, Vec3(0.5, 0.005, 0.5)));
  expect_invalid([&] { sys.add_particle(make_particle(6, 1e-3, 2500, Vec3(0.2, 0.005, 0.5))); },
                 "particle 6: id is already in use");
  expect_invalid([&] { sys.set_external_loads({}, {}); }, "one entry per particle");
  expect_invalid([&] { sys.advance(-1); }, "substeps must be >= 0");
  expect_invalid([] { DemSystem::contact_time_scale(0, 1); }, "min_mass must be > 0");
  EXPECT_EQ(sys.particles().size(), 1u);  // failed adds leave no trace
}

// What the system derives from a particle must be finite and in range, or add_particle refuses
// it naming the input (issue 24, class 1): each of these used to be accepted and gave an infinite
// or subnormal mass, an infinite kinetic energy, or a contact force or energy of inf.
TEST(DemValidation, DerivedQuantitiesOutOfRangeAreRefusedNamingTheInput) {
  DemSetup big = base_setup(1e3, 0.5, 0.5, 1e-5);
  big.domain_hi = Vec3(1e112, 1e112, 1e112);
  DemSystem huge(big);
  const Vec3 middle(5e111, 5e111, 5e111);
  expect_invalid([&] { huge.add_particle(make_particle(1, 1e110, 2500, middle)); },
                 "particle 1: radius of 1e+110 m gives a volume");
  const DemSetup good = base_setup(1e3, 0.5, 0.5, 1e-5);
  DemSystem sys(good);
  const Vec3 x(0.5, 0.5, 0.5);
  expect_invalid([&] { sys.add_particle(make_particle(2, 1e-6, 1e-300, x)); },
                 "particle 2: density of 1e-300 kg/m^3 gives the particle of radius 1e-06 m a mass of 4.18879e-318 kg");
  expect_invalid([&] { sys.add_particle(make_particle(3, 1e-3, 2500, x, Vec3(1e200, 0, 0))); },
                 "particle 3: velocity of (1e+200, 0, 0) m/s gives the particle of mass");
  ParticleInit spin = make_particle(4, 1e-3, 2500, x);
  spin.angular_velocity = Vec3(0, 0, 1e200);
  expect_invalid([&] { sys.add_particle(spin); }, "particle 4: angular_velocity of (0, 0, 1e+200) rad/s");
  spin.motion = dem::Motion::kFixed;  // held at rest: its spin is dropped
  sys.add_particle(spin);
  DemSetup heavy = good;
  heavy.gravity = Vec3(0, 0, -1e308);
  DemSystem weighed(heavy);
  expect_invalid([&] { weighed.add_particle(make_particle(5, 0.1, 2500, x)); },
                 "particle 5: gravity of (0, 0, -1e+308)");
  // A contact of the particle (against a wall: m* = m, R* = R) with a force k R* of inf.
  DemSetup stiff = base_setup(1e307, 0.5, 0.5, 1e-200);
  stiff.domain_hi = Vec3(1e3, 1e3, 1e3);
  DemSystem hard(stiff);
  expect_invalid([&] { hard.add_particle(make_particle(6, 100, 2500, Vec3(500, 500, 500))); },
                 "particle 6: contact.normal_stiffness of 1e+307 N/m");
  expect_invalid([&] { DemSystem(with_substep(good, 5e-324)); }, "substep must be > 0 s and a normal number");
  EXPECT_EQ(sys.particles().size(), 1u);  // the fixed one only
}

}  // namespace
