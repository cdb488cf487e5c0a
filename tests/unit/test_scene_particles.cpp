// The particle section of a scene (coordinator/scene_particles.cpp): the overlap check at any
// spread of sizes, the derived particle quantities refused before any server starts, and the DEM
// step against the contact time at the scene's impact speeds.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "scene.hpp"
#include "test_helpers.hpp"

namespace {

using test_helpers::kDem;
using test_helpers::refusal;
using test_helpers::replace;

struct Sphere {
  double r, x, y, z;
};

// A DEM-only scene in a box of edge `box` [m] (periodic along the axes given), linear contacts
// stiff enough for nothing but a step far below the contact time of the lightest sphere.
std::string dem_scene(const std::vector<Sphere>& spheres, double box, const std::string& periodic = "") {
  std::ostringstream s;
  s.precision(17);
  s << "domain { size { x: " << box << " y: " << box << " z: " << box << " } " << periodic << " }\n";
  s << "time { steps: 1 dt: 1e-12 }\n";
  s << "particles {\n  normal_stiffness: 1e3\n";
  for (const Sphere& p : spheres)
    s << "  particle { radius: " << p.r << " density: 2500 position { x: " << p.x << " y: " << p.y << " z: " << p.z
      << " } }\n";
  s << "}\n";
  return s.str();
}

// ---- class 5: the overlap check at any spread of sizes ---------------------------------------------

// One sphere of r = 200 um among 100 000 of r = 1 um: the grid's cells used to be the largest
// diameter across, so all the small spheres shared a few cells and the check compared every pair
// of them (5e9 comparisons, 37 s here). Now a few comparisons per sphere: the scene is accepted,
// and the same scene with one small sphere moved into the large one is refused naming that pair.
TEST(SceneParticles, OverlapCheckOfOneLargeAmongManySmallSpheres) {
  std::vector<Sphere> spheres{{2e-4, 5e-4, 5e-4, 5e-4}};  // particle[0]: the large one
  const int side = 47;                                    // 47^3 = 103 823 >= 100 000
  for (int i = 0; i < side && spheres.size() <= 100000; ++i)
    for (int j = 0; j < side && spheres.size() <= 100000; ++j)
      for (int k = 0; k < side && spheres.size() <= 100000; ++k)
        spheres.push_back({1e-6, 5e-6 + 3e-6 * i, 5e-6 + 3e-6 * j, 5e-6 + 3e-6 * k});
  ASSERT_EQ(spheres.size(), 100001u);
  const auto s = coord::parse_scene(dem_scene(spheres, 1e-3), "big.pbtxt");
  EXPECT_EQ(s.dem.particles().id_size(), 100001);
  // Small sphere 70 000 moved to overlap the large one by 0.5 um.
  spheres[70000] = {1e-6, 5e-4 + 2e-4 + 1e-6 - 0.5e-6, 5e-4, 5e-4};
  EXPECT_NE(refusal(dem_scene(spheres, 1e-3)).find("particle[70000].position: overlaps particle[0] (gap -5e-07 m)"),
            std::string::npos);
  // Back clear of it, and two small ones overlapping each other instead.
  spheres[70000] = {1e-6, 9e-4, 9e-4, 9e-4};
  spheres[60001].x = spheres[60000].x + 1.5e-6;
  spheres[60001].y = spheres[60000].y;
  spheres[60001].z = spheres[60000].z;
  EXPECT_NE(refusal(dem_scene(spheres, 1e-3)).find("particle[60001].position: overlaps particle[60000]"),
            std::string::npos);
}

// The pair reported, against every pair compared: the overlapping (i, j), i < j, with the
// smallest i, then the smallest j, in random polydisperse scenes (radii over three decades, so
// several levels of cells), closed and periodic, with and without overlaps.
TEST(SceneParticles, OverlapCheckReportsTheFirstPairOfABruteForceSearch) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> unit(0, 1);
  const double box = 1e-3;
  int refused = 0, accepted = 0;
  for (int trial = 0; trial < 60; ++trial) {
    const bool periodic = trial % 2 == 1;
    std::vector<Sphere> spheres;
    const int n = 20 + trial * 5;
    for (int i = 0; i < n; ++i) {
      const double r = 2e-7 * std::pow(1000.0, unit(rng)) * (trial % 3 == 0 ? 0.2 : 1.0);  // 0.2 .. 200 um
      auto coordinate = [&] { return periodic ? box * unit(rng) * 0.999999 : r + (box - 2 * r) * unit(rng); };
      spheres.push_back({r, coordinate(), coordinate(), coordinate()});
    }
    int first_i = -1, first_j = -1;
    for (int i = 0; i < n && first_i < 0; ++i)
      for (int j = i + 1; j < n && first_i < 0; ++j) {
        double d2 = 0;
        for (int a = 0; a < 3; ++a) {
          const double pi[3] = {spheres[i].x, spheres[i].y, spheres[i].z};
          const double pj[3] = {spheres[j].x, spheres[j].y, spheres[j].z};
          double d = pi[a] - pj[a];
          if (periodic) d -= box * std::round(d / box);
          d2 += d * d;
        }
        const double rr = spheres[i].r + spheres[j].r;
        if (d2 < rr * rr * (1 - 1e-12)) first_i = i, first_j = j;
      }
    // Radii above a quarter of a periodic box are refused before the overlap check: keep below.
    const std::string text =
        dem_scene(spheres, box, periodic ? "periodic_x: true periodic_y: true periodic_z: true" : "");
    const std::string got = refusal(text);
    if (first_i < 0) {
      EXPECT_EQ(got, "accepted") << "trial " << trial;
      ++accepted;
    } else {
      EXPECT_NE(got.find("particle[" + std::to_string(first_j) + "].position: overlaps particle[" +
                         std::to_string(first_i) + "]"),
                std::string::npos)
          << "trial " << trial << ": expected the pair (" << first_i << ", " << first_j << "), got " << got;
      ++refused;
    }
  }
  EXPECT_GT(refused, 10);
  EXPECT_GT(accepted, 5);
}

// ---- class 1: every derived particle quantity finite and in range, before any server ----------------

// A box of 1 m with three particles of about 1 kg (r = 5 cm, 2000 kg/m^3) on lines 6-8.
const char* kHeavy = R"(domain { size { x: 1 y: 1 z: 1 } }
gravity { z: -9.81 }
time { steps: 10 dt: 1e-4 }
particles {
  normal_stiffness: 10
  particle { radius: 0.05 density: 2000 position { x: 0.2 y: 0.5 z: 0.5 } }
  particle { radius: 0.05 density: 2000 position { x: 0.5 y: 0.5 z: 0.5 } }
  particle { radius: 0.05 density: 2000 position { x: 0.8 y: 0.5 z: 0.5 } }
}
)";

struct Bad {
  const char* what;
  std::string text;
  std::string expect;  // "file:line: field: ..." (part of the message)
};

// Each of these passed the check before and then gave the DEM an infinite or subnormal number
// (a mass, a moment of inertia, a kinetic energy, a weight, a damping ratio, a contact force, a
// sub-step of 0), or was refused naming the stiffness for a density that made the mass
// subnormal. Now each is refused up front, naming the field that causes it.
TEST(SceneParticles, DerivedQuantitiesOutOfRangeAreRefusedNamingTheField) {
  const std::string two = "particle { radius: 1e-4 density: 2500 position { x: 2e-4";
  const std::vector<Bad> cases = {
      {"radius 1e110: mass inf",
       replace(replace(replace(kDem, "x: 1e-3 y: 1e-3 z: 1e-3", "x: 1e112 y: 1e112 z: 1e112"),
                       "radius: 1e-4 density: 2500 position { x: 5e-4 y: 5e-4 z: 5e-4 }",
                       "radius: 1e110 density: 2500 position { x: 5e111 y: 5e111 z: 5e111 }"),
               "radius: 1e-4 density: 2500 position { x: 2e-4 y: 5e-4 z: 5e-4 }",
               "radius: 1e-4 density: 2500 position { x: 2e111 y: 5e111 z: 5e111 }"),
       "s.pbtxt:6: particles.particle[0].radius: of 1e+110 m gives a volume (4/3) pi r^3 of inf m^3"},
      {"density 1e-300: a subnormal mass",
       replace(kDem, two, "particle { radius: 1e-6 density: 1e-300 position { x: 2e-4"),
       "s.pbtxt:7: particles.particle[1].density: of 1e-300 kg/m^3 gives the particle of radius 1e-06 m a mass of "
       "4.18879e-318 kg"},
      {"velocity 1e200: kinetic energy inf",
       replace(kDem, "x: 2e-4 y: 5e-4 z: 5e-4 }", "x: 2e-4 y: 5e-4 z: 5e-4 } velocity { x: 1e200 }"),
       "s.pbtxt:7: particles.particle[1].velocity: of (1e+200, 0, 0) m/s gives the particle of mass 1.0472e-08 kg a "
       "kinetic energy m v^2 / 2 of inf J"},
      {"spin 1e200: kinetic energy inf",
       replace(kDem, "x: 2e-4 y: 5e-4 z: 5e-4 }", "x: 2e-4 y: 5e-4 z: 5e-4 } angular_velocity { z: -1e200 }"),
       "s.pbtxt:7: particles.particle[1].angular_velocity: of (0, 0, -1e+200) rad/s"},
      {"kinetic energies finite one by one, infinite together",
       replace(replace(replace(kHeavy, "x: 0.2 y: 0.5 z: 0.5 }", "x: 0.2 y: 0.5 z: 0.5 } velocity { x: 1.27e154 }"),
                       "x: 0.5 y: 0.5 z: 0.5 }", "x: 0.5 y: 0.5 z: 0.5 } velocity { y: 1.27e154 }"),
               "x: 0.8 y: 0.5 z: 0.5 }", "x: 0.8 y: 0.5 z: 0.5 } velocity { z: 1.27e154 }"),
       "s.pbtxt:8: particles.particle[2].velocity: brings the kinetic energy of the particles up to this one to inf J"},
      {"gravity times mass inf", replace(kHeavy, "gravity { z: -9.81 }", "gravity { z: -1e308 }"),
       "s.pbtxt:2: gravity: of (0, 0, -1e+308) m/s^2 gives the particle of mass 1.0472 kg a weight of inf N"},
      {"a restitution the linear dashpot cannot invert",
       replace(kDem, "normal_stiffness: 10", "normal_stiffness: 10 restitution: 1e-300"),
       "s.pbtxt:5: particles.restitution: of 1e-300 is too small for the linear dashpot"},
      {"effective moduli inf",
       replace(kDem, "normal_stiffness: 10",
               "contact_model: HERTZ_MINDLIN youngs_modulus: 1e300 poisson_ratio: -0.9999999999999999"),
       "s.pbtxt:5: particles.youngs_modulus: of 1e+300 Pa with poisson_ratio -1 gives the effective moduli E* = inf "
       "Pa"},
      {"a contact force k R* of inf",
       replace(replace(replace(replace(kHeavy, "normal_stiffness: 10", "normal_stiffness: 1e307"), "x: 1 y: 1 z: 1",
                               "x: 1e3 y: 1e3 z: 1e3"),
                       "dt: 1e-4", "dt: 1e-200"),
               "radius: 0.05 density: 2000 position { x: 0.5 y: 0.5 z: 0.5 }",
               "radius: 100 density: 2000 position { x: 500 y: 500 z: 500 }"),
       "s.pbtxt:5: particles.normal_stiffness: of 1e+307 N/m with R* = 100 m"},
      {"JKR scales inf",
       replace(replace(kDem, "normal_stiffness: 10", "contact_model: JKR youngs_modulus: 1e9 surface_energy: 1e300"),
               "dt: 1e-4", "dt: 1e-200"),
       "s.pbtxt:5: particles.surface_energy: of 1e+300 J/m^2 with R* = 0.0001 m"},
      {"adhesive walls' JKR scales inf",
       replace(replace(kDem, "normal_stiffness: 10",
                       "contact_model: JKR youngs_modulus: 1e9 surface_energy: 0.01 wall_surface_energy: 1e300"),
               "dt: 1e-4", "dt: 1e-200"),
       "s.pbtxt:5: particles.wall_surface_energy: of 1e+300 J/m^2"},
      {"a contact time of inf",
       "domain { size { x: 10 y: 10 z: 10 } }\ntime { steps: 1 dt: 1 }\nparticles {\n  normal_stiffness: 1e-300\n"
       "  particle { radius: 1 density: 1e300 position { x: 5 y: 5 z: 5 } }\n}\n",
       "s.pbtxt:4: particles.normal_stiffness: gives a contact time of inf s"},
      {"a sub-step of 0", replace(kDem, "dt: 1e-4", "dt: 5e-324"),
       // the time section finds it first (bad scene dem_substep_underflows)
       "s.pbtxt:3: time.dt: 4.94066e-324 makes the DEM sub-step dt / dem_substeps = 0 s"},
  };
  for (const Bad& c : cases) {
    const std::string got = refusal(c.text);
    EXPECT_NE(got.find(c.expect), std::string::npos)
        << c.what << ":\n  expected: " << c.expect << "\n  got:      " << got;
  }
  // The same particles in range are accepted.
  EXPECT_EQ(refusal(kDem), "accepted");
  EXPECT_EQ(refusal(kHeavy), "accepted");
  // A fixed particle is held at rest: its velocity is not the run's (as the DEM drops it).
  EXPECT_EQ(refusal(replace(kDem, "x: 2e-4 y: 5e-4 z: 5e-4 }",
                            "x: 2e-4 y: 5e-4 z: 5e-4 } velocity { x: 1e200 } kind: FIXED")),
            "accepted");
}

// ---- class 9: the DEM step against the contact time at the scene's impact speeds ---------------------

// Hertz-Mindlin spheres of the paper's Table 4 (R 2.5 um, 1400 kg/m^3, E 0.99 GPa, nu 0.31) on a
// grid in a closed box, every other one moving at `speed` along x.
std::string hertz_grid(int n_side, double speed, double dt) {
  std::ostringstream s;
  s.precision(17);
  const double pitch = 6e-6, box = pitch * (n_side + 1);
  s << "domain { size { x: " << box << " y: " << box << " z: " << box << " } }\n";
  s << "time { steps: 1 dt: " << dt << " }\n";
  s << "particles {\n  contact_model: HERTZ_MINDLIN youngs_modulus: 0.99e9 poisson_ratio: 0.31\n";
  int k = 0;
  for (int i = 1; i <= n_side; ++i)
    for (int j = 1; j <= n_side; ++j)
      for (int l = 1; l <= n_side; ++l, ++k) {
        s << "  particle { radius: 2.5e-6 density: 1400 position { x: " << pitch * i << " y: " << pitch * j
          << " z: " << pitch * l << " }";
        if (k % 2 == 1) s << " velocity { x: " << speed << " }";
        s << " }\n";
      }
  s << "}\n";
  return s.str();
}

bool warns_about_the_dem_step(const coord::ResolvedScene& s) {
  return std::any_of(s.warnings.begin(), s.warnings.end(),
                     [](const std::string& w) { return w.find("DEM step is") != std::string::npos; });
}

// 10 648 such spheres, half at rest, half at 0.1 m/s: they meet at 0.1 m/s, and a Hertz
// collision of two of them lasts 2.87 (m*^2 / (R* E*^2 v))^(1/5) = 1.02e-7 s (the DEM's own
// rebound measures this law: HertzMindlinSystem.WallReboundHasTheRequestedRestitution). The old
// estimate, sqrt(m/k_N) at an overlap of 1 % of R*, was 3.2e-8 s and warned at a sub-step of
// 3e-9 s, 1/34 of the collision.
TEST(SceneParticles, HertzContactTimeIsTheCollisionAtTheImpactSpeed) {
  const auto s = coord::parse_scene(hertz_grid(22, 0.1, 3e-7), "hm.pbtxt");
  ASSERT_EQ(s.dem.particles().id_size(), 10648);
  const double m = 1400 * 4.0 / 3.0 * std::acos(-1.0) * std::pow(2.5e-6, 3);
  const double e_star = 0.99e9 / (2 * (1 - 0.31 * 0.31));
  const double hertz = 2.8682657 * std::pow((m / 2) * (m / 2) / (1.25e-6 * e_star * e_star * 0.1), 0.2);
  EXPECT_NEAR(hertz, 1.02e-7, 0.005e-7);
  EXPECT_NEAR(s.dem_contact_time, hertz, 1e-6 * hertz);
  EXPECT_NE(s.dem_contact_estimate.find("at v = 0.1 m/s from the start's velocities"), std::string::npos)
      << s.dem_contact_estimate;
  EXPECT_FALSE(warns_about_the_dem_step(s));
  // Faster impacts are shorter, 2^(-1/5) for twice the speed; the warning (a twentieth) and the
  // refusal (a fifth) are where they were, on the new time.
  const auto fast = coord::parse_scene(hertz_grid(3, 0.2, 3e-7), "hm.pbtxt");
  EXPECT_NEAR(fast.dem_contact_time, hertz * std::pow(2.0, -0.2), 1e-6 * hertz);
  EXPECT_TRUE(warns_about_the_dem_step(coord::parse_scene(hertz_grid(3, 0.1, 0.06 * hertz * 100), "hm.pbtxt")));
  EXPECT_FALSE(warns_about_the_dem_step(coord::parse_scene(hertz_grid(3, 0.1, 0.04 * hertz * 100), "hm.pbtxt")));
  EXPECT_NE(refusal(hertz_grid(3, 0.1, 0.21 * hertz * 100)).find("youngs_modulus: the DEM step"), std::string::npos);
  EXPECT_EQ(refusal(hertz_grid(3, 0.1, 0.19 * hertz * 100)), "accepted");
}

// The refusal names what makes the contact short: the lightest particle's density (far below
// any solid's), the surface energy (adhesion stiffens the contact at zero load), the particle
// whose start velocity makes the impact hard, gravity; the stiffness only where nothing else
// stands out. Each of the first four used to be blamed on the stiffness (normal_stiffness or
// youngs_modulus).
TEST(SceneParticles, DemStepRefusalNamesWhatSetsTheShortContact) {
  const std::string hertz = "contact_model: HERTZ_MINDLIN youngs_modulus: 1e9";
  const std::vector<Bad> cases = {
      {"a density of 1e-300 (a normal mass: r = 0.1 m)",
       replace(replace(replace(kHeavy, "radius: 0.05 density: 2000 position { x: 0.5",
                               "radius: 0.1 density: 1e-300 position { x: 0.5"),
                       "dt: 1e-4", "dt: 1e-3"),
               "normal_stiffness: 10", "normal_stiffness: 10"),
       "s.pbtxt:7: particles.particle[1].density: the DEM step dt/100 = 1e-05 s exceeds a fifth of the contact time"},
      {"a surface energy of 1e6 J/m^2",
       replace(replace(kDem, "normal_stiffness: 10", "contact_model: JKR youngs_modulus: 1e9 surface_energy: 1e6"),
               "dt: 1e-4", "dt: 1e-4"),
       "s.pbtxt:5: particles.surface_energy: the DEM step"},
      {"a start at 100 m/s",
       replace(replace(kDem, "normal_stiffness: 10", hertz), "x: 2e-4 y: 5e-4 z: 5e-4 }",
               "x: 2e-4 y: 5e-4 z: 5e-4 } velocity { x: 100 }"),
       "s.pbtxt:7: particles.particle[1].velocity: the DEM step"},
      {"gravity of 1e8 m/s^2",
       replace(replace(kDem, "normal_stiffness: 10", hertz), "gravity { z: -9.81 }", "gravity { z: -1e8 }"),
       "s.pbtxt:2: gravity: the DEM step"},
      {"a stiff spring", replace(kDem, "normal_stiffness: 10", "normal_stiffness: 1e9"),
       "s.pbtxt:5: particles.normal_stiffness: the DEM step"},
      {"a stiff material at ordinary speeds",
       replace(replace(kDem, "normal_stiffness: 10", "contact_model: HERTZ_MINDLIN youngs_modulus: 1e15"), "dt: 1e-4",
               "dt: 1e-4"),
       "s.pbtxt:5: particles.youngs_modulus: the DEM step"},
      {"a damping stronger than the spring",
       replace(kDem, "normal_stiffness: 10", "normal_stiffness: 2e3 restitution: 1e-4"),
       "s.pbtxt:5: particles.restitution: the DEM step"},
  };
  for (const Bad& c : cases) {
    const std::string got = refusal(c.text);
    EXPECT_NE(got.find(c.expect), std::string::npos)
        << c.what << ":\n  expected: " << c.expect << "\n  got:      " << got;
  }
}

// Gravity gives an impact speed against what it does not move: the floor of a closed box
// (sqrt(2 g H)), a fixed particle (g t over the run where nothing else stops the fall); in a
// vacuum with g along periodic axes only, free particles fall together and meet at no speed.
TEST(SceneParticles, GravityGivesImpactSpeedAgainstWhatItDoesNotMove) {
  const std::string hertz = replace(kDem, "normal_stiffness: 10", "contact_model: HERTZ_MINDLIN youngs_modulus: 1e6");
  auto speed = [](const coord::ResolvedScene& s) {
    const auto at = s.dem_contact_estimate.find("at v = ");
    return at == std::string::npos ? 0.0 : std::stod(s.dem_contact_estimate.substr(at + 7));
  };
  EXPECT_NEAR(speed(coord::parse_scene(hertz, "s.pbtxt")), std::sqrt(2 * 9.81 * 1e-3), 1e-5);
  const std::string periodic = replace(hertz, "z: 1e-3 } }", "z: 1e-3 } periodic_z: true }");
  const auto together = coord::parse_scene(periodic, "s.pbtxt");
  EXPECT_NE(together.dem_contact_estimate.find("no impact speed in the scene"), std::string::npos)
      << together.dem_contact_estimate;
  const auto onto_fixed = coord::parse_scene(
      replace(periodic, "x: 2e-4 y: 5e-4 z: 5e-4 }", "x: 2e-4 y: 5e-4 z: 5e-4 } kind: FIXED"), "s.pbtxt");
  EXPECT_NEAR(speed(onto_fixed), 9.81 * 10 * 1e-4, 1e-9);  // g t over 10 steps of 1e-4 s
}

}  // namespace

namespace {

// ---- walls of their own: adhesion per plane and obstacle, periodicity per axis ------------------

TEST(SceneParticles, WallsAndObstaclesCarryTheirOwnAdhesionToTheDem) {
  const std::string text = R"(domain { size { x: 1e-3 y: 1e-3 z: 1e-3 } periodic_x: true
  obstacles { box { lo { x: 0 y: 0 z: 0 } hi { x: 1e-3 y: 1e-3 z: 1e-4 } non_adhesive: true } }
  obstacles { half_space { point { z: 9e-4 } normal { z: -1 } surface_energy: 0.02 } } }
time { steps: 1 dt: 1e-9 }
particles {
  contact_model: JKR youngs_modulus: 1e7 poisson_ratio: 0.3 restitution: 0.5 friction: 0.3
  surface_energy: 0.001 critical_rolling_angle: 0.01 wall_surface_energy: 0.005
  periodic_x: false
  wall { point { y: 9e-4 } normal { y: -1 } non_adhesive: true }
  particle { radius: 5e-5 density: 2500 position { x: 5e-4 y: 5e-4 z: 5e-4 } }
}
)";
  const coord::ResolvedScene r = coord::parse_scene(text, "walls.pbtxt");
  // Particles walled in x although the domain is periodic there.
  EXPECT_FALSE(r.dem.periodic_x());
  EXPECT_TRUE(r.periodic[0]);
  // The DEM's walls: the 4 closed box faces of x and z... then the half-space, then the plane.
  const auto& walls = r.dem.walls();
  ASSERT_GE(walls.size(), 2);
  const auto& half_space = walls[walls.size() - 2];
  const auto& plane = walls[walls.size() - 1];
  EXPECT_DOUBLE_EQ(half_space.surface_energy(), 0.02);
  EXPECT_FALSE(half_space.non_adhesive());
  EXPECT_TRUE(plane.non_adhesive());
  ASSERT_EQ(r.dem.surfaces_size(), 1);  // the box, as 12 triangles
  EXPECT_EQ(r.dem.surfaces(0).triangles_size(), 36);
  EXPECT_TRUE(r.dem.surfaces(0).non_adhesive());
  // x walls for the particles only: 2 faces of x and 2 of z, as for walled axes.
  int x_walls = 0;
  for (const auto& w : walls) x_walls += w.normal(0) != 0;
  EXPECT_EQ(x_walls, 2);
  // A surface energy where the model has no adhesion is refused, naming the plane.
  std::string linear = text;
  linear = replace(linear, "contact_model: JKR youngs_modulus: 1e7 poisson_ratio: 0.3",
                   "contact_model: LINEAR normal_stiffness: 10");
  linear = replace(linear, "  surface_energy: 0.001 critical_rolling_angle: 0.01 wall_surface_energy: 0.005\n", "");
  EXPECT_NE(refusal(linear).find("domain.obstacles[1].half_space.surface_energy: needs an adhesive contact model"),
            std::string::npos)
      << refusal(linear);
}

}  // namespace
