// The geometry core: closest points on triangles by feature, welding, box surfaces, checks.
#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include "geometry/closest_point.hpp"
#include "geometry/mesh.hpp"

namespace {

using geom::Feature;
using geom::Vec3;

const Vec3 A{0, 0, 0}, B{1, 0, 0}, C{0, 1, 0};

TEST(ClosestPoint, EachVoronoiRegionGivesItsFeatureAndTheExactPoint) {
  struct Case {
    Vec3 p, expected;
    Feature feature;
  };
  const Case cases[] = {
      {{0.2, 0.3, 0.7}, {0.2, 0.3, 0}, Feature::kFace}, {{0.5, -1, 0.2}, {0.5, 0, 0}, Feature::kEdgeAB},
      {{1, 1, -0.3}, {0.5, 0.5, 0}, Feature::kEdgeBC},  {{-2, 0.25, 1}, {0, 0.25, 0}, Feature::kEdgeCA},
      {{-1, -1, 0.5}, {0, 0, 0}, Feature::kVertexA},    {{3, -0.5, 0}, {1, 0, 0}, Feature::kVertexB},
      {{-0.1, 2, 4}, {0, 1, 0}, Feature::kVertexC},
  };
  for (const Case& c : cases) {
    const geom::ClosestPoint q = geom::closest_point_on_triangle(c.p, A, B, C);
    EXPECT_EQ(q.feature, c.feature) << c.p.transpose();
    // Exact to rounding: the features are the unit triangle's, the points short sums.
    EXPECT_LT((q.point - c.expected).norm(), 1e-15) << c.p.transpose();
  }
}

TEST(ClosestPoint, AboveAFlatFloorTheHeightIsExactlyRemoved) {
  const Vec3 a{-1e-5, -1e-5, 2e-6}, b{3e-5, -1e-5, 2e-6}, c{-1e-5, 4e-5, 2e-6};
  const Vec3 p{1.234567e-6, 3.3e-6, 2e-6 + 1.1e-6};
  const geom::ClosestPoint q = geom::closest_point_on_triangle(p, a, b, c);
  ASSERT_EQ(q.feature, Feature::kFace);
  EXPECT_EQ(q.point.z(), 2e-6);  // the floor's own height, bit for bit
  EXPECT_EQ(q.point.x(), p.x());
  EXPECT_EQ(q.point.y(), p.y());
}

TEST(Weld, SharedCornersBecomeOneVertex) {
  const std::vector<std::array<Vec3, 3>> soup = {{A, B, C}, {B, Vec3{1, 1, 0}, C}};
  const geom::Surface s = geom::weld("quad", soup);
  EXPECT_EQ(s.vertices.size(), 4u);
  ASSERT_EQ(s.triangles.size(), 2u);
  EXPECT_EQ(s.triangles[1][0], s.triangles[0][1]);
  EXPECT_EQ(s.triangles[1][2], s.triangles[0][2]);
}

TEST(BoxSurface, TwelveTrianglesFacingOutwardsCoverTheArea) {
  const Vec3 lo{1, 2, 3}, hi{2, 4, 7};
  const geom::Surface s = geom::box_surface("box", lo, hi);
  ASSERT_EQ(s.triangles.size(), 12u);
  EXPECT_FALSE(geom::surface_problem(s));
  const Vec3 centre = 0.5 * (lo + hi);
  double area = 0;
  for (const geom::Triangle& t : s.triangles) {
    const Vec3 &a = s.vertices[t[0]], &b = s.vertices[t[1]], &c = s.vertices[t[2]];
    const Vec3 n = (b - a).cross(c - a);
    EXPECT_GT(n.dot((a + b + c) / 3 - centre), 0) << "a triangle faces into the box";
    area += 0.5 * n.norm();
  }
  EXPECT_DOUBLE_EQ(area, 2 * (1 * 2 + 2 * 4 + 1 * 4));
}

TEST(SurfaceProblem, NamesTheTriangleAndWhatIsWrong) {
  geom::Surface s = geom::weld("s", {{A, B, C}, {A, B, Vec3{2, 0, 0}}});
  const auto p = geom::surface_problem(s);
  ASSERT_TRUE(p);
  EXPECT_NE(p->find("triangle 1"), std::string::npos) << *p;
  EXPECT_NE(p->find("degenerate"), std::string::npos) << *p;
  s = geom::weld("s", {{A, B, Vec3{0, std::nan(""), 0}}});
  EXPECT_NE(geom::surface_problem(s).value_or("").find("not finite"), std::string::npos);
  s.triangles[0][2] = 9;
  EXPECT_NE(geom::surface_problem(s).value_or("").find("beyond"), std::string::npos);
}

}  // namespace
