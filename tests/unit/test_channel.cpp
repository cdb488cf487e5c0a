// The curved channel of the paper's section 4.2 (geometry/channel.hpp) and the solid cells of
// triangulated walls (geometry/solid_cells.hpp), against exact figures and against the fluid
// library's own box and half-space masks.
#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string>
#include <vector>

#include "fluid/fluid.hpp"
#include "geometry/channel.hpp"
#include "geometry/closest_point.hpp"
#include "geometry/mesh.hpp"
#include "geometry/solid_cells.hpp"

namespace {

using geom::Vec3;

constexpr double kPi = std::numbers::pi;
constexpr double kInf = std::numeric_limits<double>::infinity();

// Table 6 of the paper, SI.
geom::ChannelSpec table6(double alpha) {
  geom::ChannelSpec s;
  s.aperture = 20e-6;
  s.period = 130e-6;
  s.width = 30e-6;
  s.open_angle_deg = alpha;
  s.origin = {-65e-6, 5e-6, -3e-6};
  return s;
}

double theta_of(double alpha) { return (90.0 - alpha / 2.0) * kPi / 180.0; }

double distance(const Vec3& p, const geom::Surface& s) {
  double best = kInf;
  for (const geom::Triangle& t : s.triangles) {
    const auto q = geom::closest_point_on_triangle(p, s.vertices[t[0]], s.vertices[t[1]], s.vertices[t[2]]);
    best = std::min(best, (p - q.point).norm());
  }
  return best;
}

// The wall as a graph z(x): its vertices at y = origin.y are the polyline, in order of x.
double wall_z(const geom::Surface& wall, double x) {
  for (std::size_t k = 0; k + 2 < wall.vertices.size(); k += 2) {
    const Vec3 &a = wall.vertices[k], &b = wall.vertices[k + 2];
    if (x >= a.x() && x <= b.x()) return a.z() + (b.z() - a.z()) * (x - a.x()) / (b.x() - a.x());
  }
  ADD_FAILURE() << "x = " << x << " beyond the wall";
  return 0;
}

std::string refusal(const geom::ChannelSpec& s) {
  try {
    geom::make_channel(s);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

class ChannelAngles : public ::testing::TestWithParam<double> {};

TEST_P(ChannelAngles, WallsAreSoundAndTileThePeriodExactly) {
  const geom::ChannelSpec spec = table6(GetParam());
  const geom::Channel c = geom::make_channel(spec);
  EXPECT_EQ(c.walls[0].name, "lower");
  EXPECT_EQ(c.walls[1].name, "upper");
  const double th = theta_of(spec.open_angle_deg), h = spec.aperture / 2;
  const double depth = spec.period / 4 * std::tan(th);
  // The height the header states; rounding of sums of a few lengths of 1e-4 m: 1e-12 relative.
  EXPECT_NEAR(c.box_size.z(), depth + h / std::cos(th) + h + 2 * spec.aperture, 1e-12 * c.box_size.z());
  EXPECT_EQ(c.box_size.x(), spec.period);
  EXPECT_EQ(c.box_size.y(), spec.width);
  for (const geom::Surface& wall : c.walls) {
    EXPECT_FALSE(geom::surface_problem(wall)) << *geom::surface_problem(wall);
    EXPECT_EQ(wall.triangles.size(), 8u);
    const auto b = geom::bounds(wall);
    // Exactly the period and the width: the walls tile with their periodic images.
    EXPECT_EQ(b[0].x(), spec.origin.x());
    EXPECT_EQ(b[1].x(), spec.origin.x() + spec.period);
    EXPECT_EQ(b[0].y(), spec.origin.y());
    EXPECT_EQ(b[1].y(), spec.origin.y() + spec.width);
    // Same z at both ends of the period, bit for bit: no step across the seam.
    EXPECT_EQ(wall.vertices.front().z(), wall.vertices.back().z());
  }
  // One aperture of solid below the lowest point and above the highest (rounding as above).
  EXPECT_NEAR(geom::bounds(c.walls[0])[0].z(), spec.origin.z() + spec.aperture, 1e-12 * c.box_size.z());
  EXPECT_NEAR(geom::bounds(c.walls[1])[1].z(), spec.origin.z() + c.box_size.z() - spec.aperture,
              1e-12 * c.box_size.z());
}

TEST_P(ChannelAngles, TheApertureIsExactPerpendicularToEverySegment) {
  const geom::ChannelSpec spec = table6(GetParam());
  const geom::Channel c = geom::make_channel(spec);
  const double th = theta_of(spec.open_angle_deg), h = spec.aperture / 2;
  // Turn of the centreline at its corners 1, 2, 3 (none at the seam, corners 0 and 4). Within
  // h tan(|turn|/2) of a corner the inner wall's mitre point is the nearest, farther than h.
  const double turn[5] = {0, th, 2 * th, th, 0};
  // Rounding: coordinates of size P = 1.3e-4 m carry ~1e-20 m, 1e-15 of h; 1e-12 leaves room.
  const double tol = 1e-12 * h;
  int samples = 0;
  for (int j = 0; j < 4; ++j) {
    const Vec3 a = c.centreline[j], b = c.centreline[j + 1];
    const double length = (b - a).norm();
    const double m0 = h * std::tan(turn[j] / 2), m1 = h * std::tan(turn[j + 1] / 2);
    for (int k = 0; k <= 10; ++k) {
      const double s = m0 + (length - m0 - m1) * k / 10.0;
      const Vec3 p = a + (b - a) * (s / length);
      EXPECT_NEAR(distance(p, c.walls[0]), h, tol) << "segment " << j << " s " << s;
      EXPECT_NEAR(distance(p, c.walls[1]), h, tol) << "segment " << j << " s " << s;
      ++samples;
    }
  }
  EXPECT_EQ(samples, 44);
  // At a corner the outer wall is h away, the inner wall's mitre point h / cos(turn/2): the V's
  // bottom turns left (inner wall: upper), the straight-to-leg corners turn right (inner: lower).
  EXPECT_NEAR(distance(c.centreline[2], c.walls[0]), h, tol);
  EXPECT_NEAR(distance(c.centreline[2], c.walls[1]), h / std::cos(th), tol);
  for (int j : {1, 3}) {
    EXPECT_NEAR(distance(c.centreline[j], c.walls[1]), h, tol);
    EXPECT_NEAR(distance(c.centreline[j], c.walls[0]), h / std::cos(th / 2), tol);
  }
}

TEST_P(ChannelAngles, NormalsPointIntoTheChannel) {
  const geom::ChannelSpec spec = table6(GetParam());
  const geom::Channel c = geom::make_channel(spec);
  for (int w = 0; w < 2; ++w) {
    const geom::Surface& wall = c.walls[w];
    for (const geom::Triangle& t : wall.triangles) {
      const Vec3 &a = wall.vertices[t[0]], &b = wall.vertices[t[1]], &d = wall.vertices[t[2]];
      const Vec3 n = (b - a).cross(d - a).normalized();
      // The profile is extruded along y: n_y is zero up to the rounding of a product (this
      // file may contract dz dx - dx dz into a fused multiply-add): 1e-15 of |n| = 1.
      EXPECT_LE(std::abs(n.y()), 1e-15);
      const Vec3 centroid = (a + b + d) / 3;
      // A quarter aperture along the normal lands between the walls; against it, in the solid.
      const Vec3 in = centroid + spec.aperture / 4 * n, out = centroid - spec.aperture / 4 * n;
      EXPECT_GT(in.z(), wall_z(c.walls[0], in.x()));
      EXPECT_LT(in.z(), wall_z(c.walls[1], in.x()));
      if (w == 0) {
        EXPECT_LT(out.z(), wall_z(c.walls[0], out.x()));
      } else {
        EXPECT_GT(out.z(), wall_z(c.walls[1], out.x()));
      }
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Table6, ChannelAngles, ::testing::Values(60.0, 90.0, 120.0, 180.0),
                         [](const auto& info) { return "alpha" + std::to_string(int(info.param)); });

TEST(Channel, StraightSlotHasFlatWallsAtHalfTheApertureFromItsCentre) {
  const geom::ChannelSpec spec = table6(180);
  const geom::Channel c = geom::make_channel(spec);
  const double z0 = c.centreline[0].z();
  EXPECT_NEAR(z0, spec.origin.z() + 1.5 * spec.aperture, 1e-12 * spec.aperture);  // rounding of a short sum
  for (const Vec3& v : c.walls[0].vertices) EXPECT_EQ(v.z(), z0 - spec.aperture / 2);
  for (const Vec3& v : c.walls[1].vertices) EXPECT_EQ(v.z(), z0 + spec.aperture / 2);
  EXPECT_EQ(c.box_size.z(), 3 * spec.aperture);
}

TEST(Channel, BadSpecsAreRefusedNamingTheMember) {
  const double bad[] = {0.0, -1e-6, std::nan(""), kInf};
  for (const double v : bad) {
    geom::ChannelSpec s = table6(90);
    s.aperture = v;
    EXPECT_NE(refusal(s).find("ChannelSpec.aperture must be positive and finite"), std::string::npos) << v;
    s = table6(90);
    s.period = v;
    EXPECT_NE(refusal(s).find("ChannelSpec.period"), std::string::npos) << v;
    s = table6(90);
    s.width = v;
    EXPECT_NE(refusal(s).find("ChannelSpec.width"), std::string::npos) << v;
  }
  for (const double alpha : {0.0, -30.0, 180.5, 360.0, std::nan("")}) {
    EXPECT_NE(refusal(table6(alpha)).find("ChannelSpec.open_angle_deg must be in (0, 180]"), std::string::npos)
        << alpha;
  }
  geom::ChannelSpec s = table6(90);
  s.origin.y() = std::nan("");
  EXPECT_NE(refusal(s).find("ChannelSpec.origin"), std::string::npos);
}

TEST(Channel, AnInnerWallThatWouldFoldOverIsRefusedNamingTheLimit) {
  // Period = aperture: the upper wall's legs (x-span P/4 - h tan(theta/2)) vanish at
  // theta/2 = atan(P / (2 a)) = atan(1/2), alpha = 180 - 4 atan(1/2) = 73.7398 degrees.
  EXPECT_NEAR(geom::min_open_angle_deg(20, 20), 180 - 4 * std::atan(0.5) * 180 / kPi, 1e-12);
  EXPECT_EQ(geom::min_open_angle_deg(20e-6, 130e-6), 0.0);  // Table 6: no limit
  geom::ChannelSpec s{20, 20, 30, 70};
  const std::string why = refusal(s);
  EXPECT_NE(why.find("folds the inner (upper) wall"), std::string::npos) << why;
  EXPECT_NE(why.find("73.7398 degrees"), std::string::npos) << why;
  s.open_angle_deg = 180 - 4 * std::atan(0.5) * 180 / kPi;  // exactly at the limit: zero-length legs
  EXPECT_NE(refusal(s).find("open_angle_deg"), std::string::npos);
  s.open_angle_deg = 75;
  const geom::Channel c = geom::make_channel(s);
  for (const geom::Surface& wall : c.walls) EXPECT_FALSE(geom::surface_problem(wall));
  // Small open angles are fine when the period is long: deep legs, nothing folds.
  EXPECT_NO_THROW(geom::make_channel(table6(5)));
}

// ---- solid cells ---------------------------------------------------------------------------------

std::vector<std::uint8_t> surfaces_mask(int nx, int ny, int nz, const Vec3& origin, double dx,
                                        const std::vector<geom::Surface>& surfaces, std::array<bool, 3> periodic) {
  std::vector<std::uint8_t> mask;
  geom::mark_solid_surfaces(mask, nx, ny, nz, origin, dx, surfaces, periodic);
  return mask;
}

TEST(SolidCells, StraightSlotEqualsTheHalfSpaceMask) {
  // Cell units: walls at z = 20 and 40, centres at k + 1/2, none on a wall.
  const geom::Channel c = geom::make_channel({20, 130, 30, 180});
  const auto mask = surfaces_mask(130, 30, 60, {0, 0, 0}, 1, {c.walls[0], c.walls[1]}, {true, true, false});
  std::vector<std::uint8_t> ref;
  fluid::mark_solid_halfspace(ref, 130, 30, 60, {0, 0, 20}, {0, 0, 1});
  fluid::mark_solid_halfspace(ref, 130, 30, 60, {0, 0, 40}, {0, 0, -1});
  EXPECT_TRUE(mask == ref);
  // The Table 6 slot in SI, in a lattice whose origin is the channel's: the same cells.
  const geom::ChannelSpec si = table6(180);
  const geom::Channel c_si = geom::make_channel(si);
  EXPECT_TRUE(surfaces_mask(130, 30, 60, si.origin, 1e-6, {c_si.walls[0], c_si.walls[1]}, {true, true, false}) == ref);
}

TEST(SolidCells, WallsThroughCellCentresMakeThoseCellsSolidAsAClosedBox) {
  // Channel origin z = -1/2 in a lattice at 0: walls at z = 19.5 and 39.5, through the centres of
  // the layers k = 19 and 39, which are solid (on the wall), as in mark_solid_box's closed box.
  geom::ChannelSpec s{20, 130, 30, 180, {0, 0, -0.5}};
  const geom::Channel c = geom::make_channel(s);
  const auto mask = surfaces_mask(130, 30, 60, {0, 0, 0}, 1, {c.walls[0], c.walls[1]}, {true, true, false});
  std::vector<std::uint8_t> ref;
  fluid::mark_solid_box(ref, 130, 30, 60, {-kInf, -kInf, -kInf}, {kInf, kInf, 19.5});
  fluid::mark_solid_box(ref, 130, 30, 60, {-kInf, -kInf, 39.5}, {kInf, kInf, kInf});
  EXPECT_TRUE(mask == ref);
}

TEST(SolidCells, AClosedBoxMarksTheCellsOfMarkSolidBox) {
  struct Case {
    Vec3 lo, hi;
    std::array<bool, 3> periodic;
  };
  // Lattice 14 x 11 x 13, origin (-2, 1, 0.5), dx = 0.5: box corners in cell units are
  // (corner - origin) / dx, exact for these binary fractions (the last case: faces through
  // centres) and far from any centre for the others.
  const Vec3 origin{-2, 1, 0.5};
  const double dx = 0.5;
  const Case cases[] = {
      {{-0.83, 1.61, 1.37}, {3.12, 5.4, 5.93}, {true, true, true}},     // unaligned, inside
      {{-0.83, 1.61, 1.37}, {3.12, 5.4, 5.93}, {false, false, false}},  // the same, walls
      {{-3.1, 2.2, -0.4}, {0.7, 9.3, 3.3}, {false, false, false}},      // out through three faces
      {{-0.75, 1.25, 1.75}, {2.25, 4.75, 5.25}, {true, false, true}},   // faces through centres
  };
  for (const Case& k : cases) {
    const geom::Surface box = geom::box_surface("box", k.lo, k.hi);
    const auto mask = surfaces_mask(14, 11, 13, origin, dx, {box}, k.periodic);
    std::vector<std::uint8_t> ref;
    const Vec3 lo = (k.lo - origin) / dx, hi = (k.hi - origin) / dx;
    fluid::mark_solid_box(ref, 14, 11, 13, {lo.x(), lo.y(), lo.z()}, {hi.x(), hi.y(), hi.z()});
    EXPECT_TRUE(mask == ref) << k.lo.transpose() << " / " << k.hi.transpose();
  }
  // Two boxes in one call: both marked.
  const geom::Surface a = geom::box_surface("a", {-1.6, 1.2, 0.9}, {-0.1, 2.9, 2.6});
  const geom::Surface b = geom::box_surface("b", {1.1, 3.3, 3.1}, {4.2, 6.1, 6.7});
  std::vector<std::uint8_t> ref;
  fluid::mark_solid_box(ref, 14, 11, 13, {0.8, 0.4, 0.8}, {3.8, 3.8, 4.2});
  fluid::mark_solid_box(ref, 14, 11, 13, {6.2, 4.6, 5.2}, {12.4, 10.2, 12.4});
  EXPECT_TRUE(surfaces_mask(14, 11, 13, origin, dx, {a, b}, {false, false, false}) == ref);
}

TEST(SolidCells, WithoutASurfaceNearbyTheWholeLatticeTakesOneSide) {
  // No band cell at all: a direct query decides. Inside a large closed box: all solid. (Not
  // periodic: on a periodic axis the box's images, one per period, would cut the lattice.)
  const auto inside = surfaces_mask(6, 5, 4, {0, 0, 0}, 1, {geom::box_surface("big", {-50, -50, -50}, {50, 50, 50})},
                                    {false, false, false});
  EXPECT_EQ(std::count(inside.begin(), inside.end(), 1), 6 * 5 * 4);
  const auto outside = surfaces_mask(6, 5, 4, {0, 0, 0}, 1, {geom::box_surface("far", {40, 40, 40}, {50, 50, 50})},
                                     {false, false, false});
  EXPECT_EQ(std::count(outside.begin(), outside.end(), 1), 0);
  EXPECT_EQ(std::count(outside.begin(), outside.end(), 0), 6 * 5 * 4);
}

TEST(SolidCells, AnOpenSurfaceEndingInsideTheBoxIsRefused) {
  // A plate in the middle of the box: above and below meet around its edge.
  const geom::Surface plate = geom::weld("plate", {{Vec3{5, 5, 10}, Vec3{15, 5, 10}, Vec3{15, 15, 10}},
                                                   {Vec3{5, 5, 10}, Vec3{15, 15, 10}, Vec3{5, 15, 10}}});
  std::vector<std::uint8_t> mask;
  try {
    geom::mark_solid_surfaces(mask, 20, 20, 20, {0, 0, 0}, 1, {plate}, {false, false, false});
    ADD_FAILURE() << "not refused";
  } catch (const std::invalid_argument& e) {
    const std::string why = e.what();
    EXPECT_NE(why.find("surface \"plate\""), std::string::npos) << why;
    EXPECT_NE(why.find("ends inside the box"), std::string::npos) << why;
  }
}

TEST(SolidCells, BadArgumentsAreRefused) {
  const geom::Surface box = geom::box_surface("box", {1, 1, 1}, {2, 2, 2});
  std::vector<std::uint8_t> mask(7);
  EXPECT_THROW(geom::mark_solid_surfaces(mask, 2, 2, 2, {0, 0, 0}, 1, {box}, {}), std::invalid_argument);
  mask.clear();
  EXPECT_THROW(geom::mark_solid_surfaces(mask, 0, 2, 2, {0, 0, 0}, 1, {box}, {}), std::invalid_argument);
  EXPECT_THROW(geom::mark_solid_surfaces(mask, 2, 2, 2, {0, 0, 0}, 0, {box}, {}), std::invalid_argument);
  EXPECT_THROW(geom::mark_solid_surfaces(mask, 2, 2, 2, {0, std::nan(""), 0}, 1, {box}, {}), std::invalid_argument);
  geom::Surface broken = box;
  broken.triangles[3][1] = 99;
  try {
    geom::mark_solid_surfaces(mask, 2, 2, 2, {0, 0, 0}, 1, {broken}, {});
    ADD_FAILURE() << "not refused";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("surface \"box\": triangle 3"), std::string::npos) << e.what();
  }
}

// Connected regions of the cells with mask value `v` (face neighbours, periodic x and y); sets
// `crosses_x` when a region links cells x = 0 and x = nx - 1.
int regions(const std::vector<std::uint8_t>& mask, int nx, int ny, int nz, std::uint8_t v, bool& crosses_x) {
  std::vector<int> label(mask.size(), -1);
  int count = 0;
  crosses_x = false;
  auto at = [&](int i, int j, int k) {
    return std::size_t(i) + std::size_t(nx) * (std::size_t(j) + std::size_t(ny) * k);
  };
  for (std::size_t s = 0; s < mask.size(); ++s) {
    if (mask[s] != v || label[s] >= 0) continue;
    std::vector<std::size_t> queue{s};
    label[s] = count;
    for (std::size_t h = 0; h < queue.size(); ++h) {
      const int i = int(queue[h] % nx), j = int(queue[h] / nx % ny), k = int(queue[h] / nx / ny);
      const int nb[6][3] = {{(i + 1) % nx, j, k}, {(i + nx - 1) % nx, j, k},
                            {i, (j + 1) % ny, k}, {i, (j + ny - 1) % ny, k},
                            {i, j, k + 1},        {i, j, k - 1}};
      for (const auto& n : nb) {
        if (n[2] < 0 || n[2] >= nz) continue;
        const std::size_t c = at(n[0], n[1], n[2]);
        if (mask[c] != v) continue;
        if ((i == 0 && n[0] == nx - 1) || (i == nx - 1 && n[0] == 0)) crosses_x = true;
        if (label[c] < 0) {
          label[c] = count;
          queue.push_back(c);
        }
      }
    }
    ++count;
  }
  return count;
}

class CurvedChannelCells : public ::testing::TestWithParam<double> {};

TEST_P(CurvedChannelCells, FluidIsOneRegionAcrossThePeriodWithTheProfileArea) {
  const geom::ChannelSpec spec = table6(GetParam());
  const geom::Channel c = geom::make_channel(spec);
  const double dx = 1e-6;
  const int nx = 130, ny = 30, nz = int(std::ceil(c.box_size.z() / dx));
  const auto start = std::chrono::steady_clock::now();
  const auto mask = surfaces_mask(nx, ny, nz, spec.origin, dx, {c.walls[0], c.walls[1]}, {true, true, false});
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  // The issue asks for well under a second at this size (measured: a few hundredths).
  EXPECT_LT(seconds, 1.0);

  // Each cell against the walls as graphs z(x): fluid exactly when its centre is strictly
  // between them, the same in every y slice. Centres within 1e-9 dx of a wall lie on it up to
  // rounding (either answer is right; they must only agree across y) and are counted: at
  // alpha = 90 the 45-degree legs of the lower wall are lines x + z = const through rows of
  // centres (its corner sits h tan 22.5 before P/4, and h / cos 45 - h tan 22.5 = h, so const is
  // a whole number of cells here).
  std::int64_t fluid_per_slice = 0, on_wall = 0, wrong = 0;
  for (int k = 0; k < nz; ++k)
    for (int i = 0; i < nx; ++i) {
      const double x = spec.origin.x() + (i + 0.5) * dx, z = spec.origin.z() + (k + 0.5) * dx;
      const double zl = wall_z(c.walls[0], x), zu = wall_z(c.walls[1], x);
      const bool first_fluid = mask[std::size_t(i) + std::size_t(nx) * std::size_t(ny) * k] == 0;
      if (first_fluid) ++fluid_per_slice;
      const bool ambiguous = std::abs(z - zl) < 1e-9 * dx || std::abs(z - zu) < 1e-9 * dx;
      if (ambiguous) ++on_wall;
      const bool fluid = ambiguous ? first_fluid : zl < z && z < zu;
      for (int j = 0; j < ny; ++j) {
        const bool got = mask[std::size_t(i) + std::size_t(nx) * (std::size_t(j) + std::size_t(ny) * k)] == 0;
        if (got != fluid) ++wrong;
      }
    }
  EXPECT_EQ(wrong, 0);

  bool crosses = false;
  EXPECT_EQ(regions(mask, nx, ny, nz, 0, crosses), 1);
  EXPECT_TRUE(crosses) << "the fluid does not cross the periodic x boundary";
  EXPECT_EQ(regions(mask, nx, ny, nz, 1, crosses), 2);  // the solid below and the solid above

  // Area of the profile per period: aperture times the centreline length (header). In each
  // column of cells (width dx) the fluid centres number the wall gap at the column's centre over
  // dx, to within one, so the column's cells miss the gap there by at most dx^2; the gap at the
  // centre differs from the column's mean gap only at a wall corner, by at most (slope change)
  // dx^2 / 8 (four corners per wall with slope changes tan, 2 tan, tan: tan(theta) dx^2 for
  // both). Hence |N dx^2 - A| <= P dx + tan(theta) dx^2.
  const double th = theta_of(spec.open_angle_deg);
  const double area = spec.aperture * (spec.period / 2 + spec.period / (2 * std::cos(th)));
  const double bound = spec.period * dx + std::tan(th) * dx * dx;
  const double cells_area = double(fluid_per_slice) * dx * dx;
  EXPECT_LE(std::abs(cells_area - area), bound);
  std::printf(
      "alpha %3.0f: %d x %d x %d cells in %.3f s; fluid fraction %.5f (profile %.5f), area error %+.3f %% "
      "(bound %.2f %%); centres on a wall per slice: %lld\n",
      spec.open_angle_deg, nx, ny, nz, seconds, cells_area / (spec.period * nz * dx), area / (spec.period * nz * dx),
      100 * (cells_area - area) / area, 100 * bound / area, static_cast<long long>(on_wall));
}

INSTANTIATE_TEST_SUITE_P(Table6, CurvedChannelCells, ::testing::Values(60.0, 90.0, 120.0),
                         [](const auto& info) { return "alpha" + std::to_string(int(info.param)); });

}  // namespace
