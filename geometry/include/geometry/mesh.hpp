// The solid walls of a scene as triangulated surfaces, shared by the coordinator (checks, the
// fluid's solid cells) and the DEM (particle contacts). No sockets, no protobuf.
//
// A Surface is an indexed triangle mesh: vertices welded (a vertex shared by triangles is one
// entry), each triangle (a, b, c) ordered so that its normal (b - a) x (c - a) points into the
// fluid. A surface may be open (a channel wall that runs across a periodic box) or closed.
//
// Units: SI (m, J/m^2).
#pragma once

#include <Eigen/Core>

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace geom {

using Vec3 = Eigen::Vector3d;
using Triangle = std::array<std::uint32_t, 3>;

struct Surface {
  std::string name;            // unique in a scene; messages name it
  std::vector<Vec3> vertices;  // [m]
  std::vector<Triangle> triangles;
  bool adhesive = true;                  // adhesive contact models: this surface has a surface energy
  std::optional<double> surface_energy;  // [J/m^2]; absent: the particles' value
};

// The first problem of a surface, naming the triangle (0-based) and what is wrong, or nullopt:
// a vertex index out of range, a non-finite vertex, a degenerate triangle (area below
// 1e-12 of the square of its longest edge, or an edge of zero length).
std::optional<std::string> surface_problem(const Surface& s);

// Welds a triangle soup (3 corners per triangle, as an STL file lists them) into a Surface:
// corners with bit-identical coordinates become one vertex.
Surface weld(std::string name, const std::vector<std::array<Vec3, 3>>& soup);

// The axis-aligned bounding box of the vertices ({+inf}, {-inf} when empty).
std::array<Vec3, 2> bounds(const Surface& s);

// The 12 triangles of an axis-aligned box, normals pointing out of the box (a solid obstacle).
Surface box_surface(std::string name, const Vec3& lo, const Vec3& hi);

}  // namespace geom
