// The point of a triangle nearest a point, and which feature of the triangle it lies on.
//
// The classification by Voronoi regions of the vertices, edges and face follows the derivation
// in C. Ericson, Real-Time Collision Detection (2005), section 5.1.5: the barycentric
// coordinates of the projection decide the region, and the point is exact on the region's
// feature (on an edge it lies on the segment, at a vertex it is the vertex).
#pragma once

#include "geometry/mesh.hpp"

namespace geom {

enum class Feature : std::uint8_t {
  kFace = 0,
  kEdgeAB = 1,  // edges by their end corners: AB, BC, CA
  kEdgeBC = 2,
  kEdgeCA = 3,
  kVertexA = 4,
  kVertexB = 5,
  kVertexC = 6,
};

struct ClosestPoint {
  Vec3 point;
  Feature feature;
};

ClosestPoint closest_point_on_triangle(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c);

inline bool is_edge(Feature f) { return f == Feature::kEdgeAB || f == Feature::kEdgeBC || f == Feature::kEdgeCA; }
inline bool is_vertex(Feature f) { return f >= Feature::kVertexA; }

}  // namespace geom
