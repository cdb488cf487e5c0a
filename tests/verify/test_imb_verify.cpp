// Verification of the immersed moving boundary coupling of the lattice Boltzmann library against
// Stokes-flow references: the drag of a periodic simple cubic array of fixed spheres (Zick &
// Homsy 1982; Sangani & Acrivos 1982) and the torque on a rotating sphere (8 pi mu R^3 omega).
// Library level, lattice units, double precision, one thread. Each case takes 1-10 s at -O3.
//
// Both use tau = 0.65, the paper's value (Table 4; physics.md section 1). The IMB scheme with BGK
// (Eq. 10's weights, Eq. 9) puts the effective surface of the sphere at a tau-dependent place, as
// bounce-back does with BGK: measured at 10 cells per diameter (c = 0.128), K / K_ref = 1.00
// (tau = 0.6), 0.988 (0.65), 0.973 (0.7), 0.945 (0.8), 0.89 (1.0), 0.84 (1.2); the rotating
// sphere's torque is 0.983 (tau = 0.65) and 0.92 (tau = 1) of Stokes. The 5 % bounds below hold
// for tau <~ 0.75 only. (A TRT collision with a magic parameter would remove this dependence.)
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

#include "fluid/fluid.hpp"

namespace fluid {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kTau = 0.65;
constexpr double kNu = (kTau - 0.5) / 3.0;  // kinematic = dynamic viscosity (rho0 = 1)

// Drag factor K = F / (6 pi mu a U) of a simple cubic array of spheres at solid fraction c:
// Sangani & Acrivos (1982, Int. J. Multiphase Flow 8:343) series, which extends Hasimoto's (1959)
// 1 - 1.7601 c^(1/3) + c - 1.5593 c^2 by two terms,
//   1 / K = 1 - 1.7601 c^(1/3) + c - 1.5593 c^2 + 3.9799 c^(8/3) - 3.0734 c^(10/3).
// U is the superficial velocity (flux per unit cross-section of the whole array) and F the force
// on one sphere, F = G L^3 for a mean pressure gradient G over the unit cell L^3.
double drag_factor_series(double c) {
  const double c13 = std::cbrt(c);
  return 1.0 / (1.0 - 1.7601 * c13 + c - 1.5593 * c * c + 3.9799 * std::pow(c13, 8) - 3.0734 * std::pow(c13, 10));
}

// Zick & Homsy (1982, J. Fluid Mech. 115:13), Table 2, simple cubic array (as tabulated in
// Basilisk's src/test/spheres.c): solid fraction, K.
struct ZickHomsy {
  double c, k;
};
constexpr ZickHomsy kZickHomsy[] = {{0.027, 2.008}, {0.064, 2.810}, {0.125, 4.292}, {0.216, 7.442}};

TEST(DragReference, SeriesAgreesWithZickHomsyTable) {
  // The series is the reference curve at the lattice's solid fractions; it must agree with the
  // exact multipole values of Zick & Homsy where they are tabulated. 1 %: the truncated series
  // is 0.8 % low at c = 0.216 (7.383), within 0.1 % below c = 0.13.
  for (const ZickHomsy& z : kZickHomsy)
    EXPECT_NEAR(drag_factor_series(z.c) / z.k, 1.0, z.c > 0.2 ? 1e-2 : 1.5e-3) << z.c;
}

double mean_velocity_x(const FluidSolver& solver) {
  const std::vector<double> u = solver.fields().velocity;
  double sum = 0;
  for (std::size_t i = 0; i < u.size(); i += 3) sum += u[i];
  return sum / static_cast<double>(u.size() / 3);
}

// Periodic box L^3 holding one fixed sphere of radius a = 5 (10 cells per diameter) at the box
// centre (on a lattice node): the unit cell of a simple cubic array at c = (4/3 pi a^3) / L^3.
//
// Driving: the body force G along x acts on the fluid (weighted by 1 - B in covered cells,
// Eq. 9) and stands for a mean pressure gradient. In steady state the fluid's momentum balance
// gives the Eq. 12 exchange force G (N - sum_cells B), and hydro_loads() adds V_p G (fluid.hpp),
// so the force on the sphere is F = G (L^3 - sum B + V_p): the continuum F = G L^3 up to the
// difference sum B - V_p (B < eps in partly covered cells; F / (G L^3) measured 1.011 .. 1.034).
// We use the measured F, the force the coupling hands to the DEM.
//
// Velocity: U = the mean of u_x over all L^3 cells (fields().velocity: the fluid velocity in open
// cells, the IMB blend (1 - B) u + B u_s with u_s = 0 in covered ones), i.e. the superficial
// velocity of Zick & Homsy (volume flux over the whole cross-section).
//
// K = F / (6 pi mu a U). G is set for U ~ 2e-4 (Re = U 2a / nu = 0.04: Stokes flow; the
// inertial correction of ordered arrays is O(Re^2)). The fluid starts at the U the reference
// predicts, only to skip most of the slow build-up of the mean flow (its time constant
// L^3 / (6 pi mu a K) is ~9000 steps at L = 40); the run then continues until K has settled
// (change below 2e-5 per 250 steps), which the steady state alone decides.
struct ArrayCase {
  int box;
};

class SphereArray : public ::testing::TestWithParam<ArrayCase> {};

TEST_P(SphereArray, DragFactorMatchesZickHomsy) {
  const int L = GetParam().box;
  const double a = 5.0;
  const double cells = static_cast<double>(L) * L * L;
  const double c = 4.0 / 3.0 * kPi * a * a * a / cells;
  const double k_ref = drag_factor_series(c);
  const double u_target = 2e-4;
  const double g = u_target * 6.0 * kPi * kNu * a * k_ref / cells;
  FluidSetup s;
  s.nx = s.ny = s.nz = L;
  s.tau = kTau;
  s.threads = 1;
  s.body_force = {g, 0, 0};
  s.initial_velocity = {u_target, 0, 0};
  auto solver = make_fluid_solver(s, Precision::kDouble);
  ParticleState p;
  p.radius = a;
  p.position = {L / 2.0, L / 2.0, L / 2.0};
  solver->set_particles({p});

  auto drag_factor = [&](double& force, double& u) {
    force = solver->hydro_loads()[0].force[0];
    u = mean_velocity_x(*solver);
    return force / (6.0 * kPi * kNu * a * u);
  };
  const std::int64_t chunk = 250, max_steps = 30000;
  double force = 0, u = 0, k = 0, k_prev = 0;
  std::int64_t steps = 0;
  for (; steps < max_steps; steps += chunk) {
    solver->advance(chunk);
    k = drag_factor(force, u);
    if (steps >= 4 * chunk && std::abs(k - k_prev) < 2e-5 * k) break;
    k_prev = k;
  }
  ASSERT_LT(steps, max_steps) << "K not settled";
  EXPECT_TRUE(solver->health().finite);
  // Cross-checks of the set-up: the force has built up to the pressure-gradient balance (within
  // the 3.4 % that sum B falls short of V_p at c = 0.19), no transverse force.
  EXPECT_NEAR(force / (g * cells), 1.0, 0.05);
  EXPECT_LT(std::abs(solver->hydro_loads()[0].force[1]), 1e-9 * force);
  // 5 %: the brief's bound for 10 cells per diameter. Measured K / K_ref = 0.988 .. 0.989 for
  // c = 0.008 .. 0.19 at tau = 0.65 (see the file header for other tau). Remaining drift when
  // stopped: 0.03 % of K at L = 40 (the slowest case; K = 1.5139 here, 1.5133 after 22000 steps).
  EXPECT_NEAR(k / k_ref, 1.0, 0.05) << "c " << c;
  RecordProperty("solid_fraction", std::to_string(c));
  RecordProperty("K", std::to_string(k));
  RecordProperty("K_reference", std::to_string(k_ref));
  RecordProperty("K_over_reference", std::to_string(k / k_ref));
  RecordProperty("F_over_GL3", std::to_string(force / (g * cells)));
  RecordProperty("steps", std::to_string(steps + chunk));
  std::printf("sphere array L = %d: c = %.4f, K = %.4f, K_ref = %.4f, K/K_ref = %.4f, F/(G L^3) = %.4f, steps %lld\n",
              L, c, k, k_ref, k / k_ref, force / (g * cells), static_cast<long long>(steps + chunk));
}

// Solid fractions 0.0082, 0.0266, 0.065, 0.128, 0.191. Smaller c (the brief's 0.001 needs L = 81,
// 5e5 cells and ~2e4 steps: minutes on one core) is left out; c = 0.008 already tests the dilute
// Hasimoto regime (K = 1.5, the c^(1/3) term dominating).
INSTANTIATE_TEST_SUITE_P(Imb, SphereArray,
                         ::testing::Values(ArrayCase{40}, ArrayCase{27}, ArrayCase{20}, ArrayCase{16}, ArrayCase{14}),
                         [](const auto& info) {
                           std::string name = std::to_string(info.param.box);
                           return name.insert(0, 1, 'L');  // ("L" + ... trips GCC 12's -Wrestrict)
                         });

// Sphere of radius R = 5 rotating at omega about z, centre fixed, in a periodic box L^3, fluid at
// rest initially. Unbounded Stokes flow: torque -8 pi mu R^3 omega.
//
// Box correction: the periodic array of rotlets cannot carry the mean vorticity T / (3 mu) per
// unit cell that one rotlet has (integral of curl u over a large sphere), so the periodic flow is
// the rotlet sum plus a uniform counter-rotation T / (6 mu L^3); the sphere rotates relative to it
// and T = 8 pi mu R^3 omega / (1 - phi), phi = (4/3 pi R^3) / L^3 (the conditionally convergent
// image-gradient sum vanishes by cubic symmetry). We compare T (1 - phi) with Stokes. Measured
// (centre on a node): T / T_Stokes = 0.9996 (L = 32, phi = 0.016) and 0.9887 (L = 48,
// phi = 0.0047): slope 1.0 phi, as derived, both giving T (1 - phi) / T_Stokes = 0.984.
double torque_ratio(int L, std::int64_t& steps_taken) {
  const double R = 5.0, omega = 1e-3;  // surface speed 5e-3: Stokes flow (Re_rot = omega R^2 / nu = 0.5)
  FluidSetup s;
  s.nx = s.ny = s.nz = L;
  s.tau = kTau;
  s.threads = 1;
  auto solver = make_fluid_solver(s, Precision::kDouble);
  ParticleState p;
  p.radius = R;
  p.position = {L / 2.0 + 0.37, L / 2.0 + 0.37, L / 2.0 + 0.37};  // off the lattice symmetry points
  p.angular_velocity = {0, 0, omega};
  solver->set_particles({p});
  const double stokes = 8.0 * kPi * kNu * R * R * R * omega;
  const double phi = 4.0 / 3.0 * kPi * R * R * R / (static_cast<double>(L) * L * L);
  // The torque settles over the viscous time of the box (L^2 / (4 pi^2 nu) ~ 500 steps at L = 32);
  // stop when it changes by less than 1e-4 per 250 steps.
  const std::int64_t chunk = 250, max_steps = 20000;
  double t = 0, t_prev = 0;
  std::int64_t steps = 0;
  for (; steps < max_steps; steps += chunk) {
    solver->advance(chunk);
    t = -solver->hydro_loads()[0].torque[2];
    if (steps >= 4 * chunk && std::abs(t - t_prev) < 1e-4 * t) break;
    t_prev = t;
  }
  steps_taken = steps + chunk;
  EXPECT_LT(steps, max_steps) << "torque not settled, L " << L;
  const HydroLoad load = solver->hydro_loads()[0];
  // Other components: only the lattice's lack of rotational symmetry (measured ~1e-5 of T).
  EXPECT_LT(std::abs(load.torque[0]), 1e-3 * t);
  EXPECT_LT(std::abs(load.force[0]), 1e-3 * t / R);
  return t * (1.0 - phi) / stokes;
}

TEST(RotatingSphere, TorqueMatchesStokesAfterBoxCorrection) {
  std::int64_t steps32 = 0, steps40 = 0;
  const double r32 = torque_ratio(32, steps32);
  const double r40 = torque_ratio(40, steps40);
  // 5 %: the brief's bound. Measured 0.983 at L = 32 and 40 (R = 5, tau = 0.65): the sphere
  // acts as one of radius 0.994 R; 0.92 at tau = 1.
  EXPECT_NEAR(r32, 1.0, 0.05);
  EXPECT_NEAR(r40, 1.0, 0.05);
  // The box correction removes the box dependence: the two corrected values agree to the
  // truncation of 1/(1 - phi) (O(phi^(5/3)) ~ 1e-3) plus the settling criterion.
  EXPECT_NEAR(r32 / r40, 1.0, 3e-3);
  RecordProperty("torque_over_stokes_L32", std::to_string(r32));
  RecordProperty("torque_over_stokes_L40", std::to_string(r40));
  std::printf(
      "rotating sphere: T (1 - phi) / (8 pi mu R^3 omega) = %.4f (L = 32, %lld steps), %.4f (L = 40, "
      "%lld steps)\n",
      r32, static_cast<long long>(steps32), r40, static_cast<long long>(steps40));
}

}  // namespace
}  // namespace fluid
