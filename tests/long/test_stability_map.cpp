// A reduced stability stress map (CTest label `long`; the full sweep is bench/bench_stability_map):
// the same scenes (bench/stability_cases.cpp) run in-process. Asserts that every point that goes
// unstable is caught (exit 4 with a message naming a likely cause), that stable points at
// moderate parameters are as accurate as the method allows, and that known-unstable points are
// unstable and caught. About a minute on one core.
#include <gtest/gtest.h>
#include <google/protobuf/util/json_util.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "run.hpp"
#include "scene.hpp"
#include "stability.hpp"
#include "stability_cases.hpp"
#include "summary.pb.h"

namespace {

namespace fs = std::filesystem;
namespace st = coord::stability;

struct Result {
  int code = -1;
  std::string log;
  lbmdem::summary::Summary summary;
};

Result run(const std::string& text, const std::string& name) {
  Result r;
  const auto scene = coord::parse_scene(text, name);
  coord::RunOptions opt;
  opt.transport = coord::Transport::kInproc;
  opt.out_dir = fs::temp_directory_path() / ("lbmdem_stability_" + name);
  opt.progress = false;
  std::ostringstream log;
  r.code = coord::run_scene(scene, opt, log);
  r.log = log.str();
  std::ifstream js(opt.out_dir / "summary.json");
  std::stringstream ss;
  ss << js.rdbuf();
  EXPECT_TRUE(google::protobuf::util::JsonStringToMessage(ss.str(), &r.summary).ok()) << name;
  return r;
}

// Exit 0, or exit 4 with a message that names the step and a likely cause. Anything else (exit 3,
// a crash) would be an instability the detector did not catch.
void expect_stable_or_caught(const Result& r, const std::string& name) {
  if (r.code == coord::kExitDone) return;
  EXPECT_EQ(r.code, coord::kExitUnstable) << name << ": " << r.log;
  EXPECT_EQ(r.summary.status(), "unstable") << name;
  EXPECT_NE(r.summary.message().find("unstable at step"), std::string::npos) << name << ": " << r.summary.message();
  EXPECT_NE(r.summary.message().find("likely cause"), std::string::npos) << name << ": " << r.summary.message();
}

void expect_unstable_and_caught(const Result& r, const std::string& name, const std::string& cause_word) {
  EXPECT_EQ(r.code, coord::kExitUnstable) << name << ": " << r.log;
  expect_stable_or_caught(r, name);
  EXPECT_NE(r.summary.message().find(cause_word), std::string::npos) << name << ": " << r.summary.message();
}

std::string duct_text(double tau, double u) {
  bench::DuctPoint p;
  p.tau = tau;
  p.u_lattice = u;
  return bench::duct_scene(p).text;
}

TEST(StabilityMap, DuctModerateIsAccurate) {
  struct Case {
    double tau, u, bound;
  };
  // Bounds on the relative L2 error of u_x against the exact series, 16 x 16 cross-section.
  // Half-way bounce-back slip (physics.md section 2): relative u_max error (16 L - 3)/(3 H^2),
  // L = (tau - 1/2)^2, H = 16: -0.20 % at tau 0.8, -0.37 % at tau 0.6; the L2 error over the
  // section is about twice that (the slip is a larger share of the slow flow near the walls;
  // measured 0.39 % and 0.65 %). The 8 e-folding times leave 3e-4 of start-up transient, and the
  // O(u^2) compressibility error at u <= 0.1 is below 0.1 % (the map: 0.651 % at u 0.01 and 0.1).
  // 1 % is the bound, with margin for the other precision or a different summation order.
  for (const Case& c : {Case{0.8, 0.05, 0.01}, Case{0.6, 0.1, 0.01}}) {
    const std::string name = "duct_tau" + std::to_string(c.tau) + "_u" + std::to_string(c.u);
    const Result r = run(duct_text(c.tau, c.u), name);
    ASSERT_EQ(r.code, 0) << r.log;
    ASSERT_TRUE(r.summary.has_duct_l2_error());
    EXPECT_LT(r.summary.duct_l2_error(), c.bound) << name;
    // duct_max_velocity is the largest cell-centre value, half a cell off the centre line of the
    // 16-cell duct: about 1 - 2 (0.5/8)^2 = 0.992 of the exact peak for the near-parabolic core
    // (measured 0.9924 at both points); within 0.5 % of that.
    EXPECT_NEAR(r.summary.duct_max_velocity() / r.summary.duct_exact_max_velocity(), 0.992, 0.005) << name;
    // The peak lattice velocity is what the scene was built for (Mach = u / c_s).
    EXPECT_NEAR(r.summary.max_mach() * 0.57735026918962576, c.u, 0.05 * c.u) << name;
  }
}

TEST(StabilityMap, DuctKnownUnstableIsCaught) {
  // tau 0.5005 (nu = 1.7e-4) at a peak lattice velocity of 0.25: duct Reynolds number 24000;
  // the map shows it blowing up after about 50 000 steps. Exit 4, the message naming tau.
  const Result r = run(duct_text(0.5005, 0.25), "duct_tau0.5005_u0.25");
  expect_unstable_and_caught(r, "duct tau 0.5005 u 0.25", "tau");
  // Nothing non-finite reached summary.json.
  EXPECT_TRUE(std::isfinite(r.summary.max_mach()));
  // u 0.3 at any tau is refused by the scene check (expected Mach 0.52 >= 0.5): exit 2 before a run.
  EXPECT_THROW(coord::parse_scene(duct_text(0.5005, 0.3), "duct"), coord::InputError);
}

TEST(StabilityMap, SphereLightIsCaughtHeavyIsAccurate) {
  // A sphere half as dense as the fluid under the explicit IMB coupling: unstable within the first
  // hundred steps in the map; caught, the message naming the particle.
  {
    bench::SpherePoint p;
    p.tau = 0.6;
    p.density_ratio = 0.5;
    p.re_p = 1;
    const Result r = run(bench::sphere_scene(p).text, "sphere_light");
    expect_unstable_and_caught(r, "sphere ratio 0.5", "particle");
  }
  // Density ratio 2 at Re_p 10, tau 0.6: peak speed against Abraham's unbounded terminal speed.
  // Expected below it: 6 cells per diameter under-resolve the boundary layer (README: about 7 %
  // low at 5-6 cells) and the box 6 diameters across slows the sphere (Haberman-Sayre at
  // d/W = 1/6 gives 1/K = 0.63 in Stokes flow, much less at Re 10; the map: -6.1 %). Bound:
  // between -15 % and 0.
  {
    bench::SpherePoint p;
    p.tau = 0.6;
    p.density_ratio = 2;
    p.re_p = 10;
    const auto setup = bench::sphere_scene(p);
    const Result r = run(setup.text, "sphere_heavy");
    ASSERT_EQ(r.code, 0) << r.log;
    const double err = r.summary.max_particle_speed() / setup.u_ref - 1;
    std::printf("sphere ratio 2 Re 10: peak %.5g m/s, Abraham %.5g m/s, error %+.2f %%\n",
                r.summary.max_particle_speed(), setup.u_ref, 100 * err);
    EXPECT_LT(err, 0.0);
    EXPECT_GT(err, -0.15);
  }
}

TEST(StabilityMap, SuspensionStableOrCaught) {
  // The extreme corner of the suspension map: 30 mJ/m^2 at 30 % solids. No reference: exit 0 (or a
  // caught instability), overlaps small (JKR with E = 0.99 GPa: equilibrium overlap ~1e-3 R).
  for (double gamma : {0.0, 30e-3}) {
    bench::SuspensionPoint p;
    p.surface_energy = gamma;
    p.solid_fraction = 0.3;
    p.steps = 2000;
    const Result r = run(bench::suspension_scene(p).text, "suspension_" + std::to_string(gamma));
    expect_stable_or_caught(r, "suspension");
    if (r.code == 0) {
      EXPECT_LT(r.summary.max_overlap_ratio(), 0.05);
    }
  }
}

TEST(StabilityMap, EveryUnstablePointIsCaught) {
  // A diagonal across the duct map, from the harsh corner to the gentle one: each run either
  // finishes with finite, sane output or stops with exit 4 and a likely cause.
  struct Case {
    double tau, u;
  };
  for (const Case& c : {Case{0.501, 0.25}, Case{0.505, 0.2}, Case{0.51, 0.25}, Case{0.55, 0.25}, Case{2.0, 0.25}}) {
    const std::string name = "diag_tau" + std::to_string(c.tau) + "_u" + std::to_string(c.u);
    bench::DuctPoint p;
    p.tau = c.tau;
    p.u_lattice = c.u;
    p.max_steps = 60000;
    const Result r = run(bench::duct_scene(p).text, name);
    expect_stable_or_caught(r, name);
    if (r.code == 0) {
      EXPECT_LT(r.summary.max_mach(), 1.0) << name;
      EXPECT_LT(r.summary.duct_l2_error(), 1.0) << name;
    }
  }
}

}  // namespace
