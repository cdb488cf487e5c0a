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

namespace {

std::string refusal(const std::string& text) {
  try {
    coord::parse_scene(text, "s.pbtxt");
  } catch (const coord::InputError& e) {
    return e.what();
  }
  return "accepted";
}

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

}  // namespace
