#include "geometry/mesh.hpp"

#include <Eigen/Geometry>

#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <sstream>

namespace geom {

std::optional<std::string> surface_problem(const Surface& s) {
  const std::size_t nv = s.vertices.size();
  for (std::size_t t = 0; t < s.triangles.size(); ++t) {
    const Triangle& tri = s.triangles[t];
    std::ostringstream out;
    out.precision(6);
    out << "triangle " << t << ": ";
    for (const std::uint32_t v : tri) {
      if (v >= nv) {
        out << "vertex index " << v << " beyond the " << nv << " vertices";
        return out.str();
      }
      if (!s.vertices[v].allFinite()) {
        out << "a corner is not finite (" << s.vertices[v].transpose() << ")";
        return out.str();
      }
    }
    const Vec3 &a = s.vertices[tri[0]], &b = s.vertices[tri[1]], &c = s.vertices[tri[2]];
    const double longest2 = std::max({(b - a).squaredNorm(), (c - b).squaredNorm(), (a - c).squaredNorm()});
    const double area2 = (b - a).cross(c - a).norm();  // twice the area
    if (!(longest2 > 0) || !std::isfinite(longest2) || !(area2 > 1e-12 * longest2)) {
      out << "degenerate (corners (" << a.transpose() << "), (" << b.transpose() << "), (" << c.transpose()
          << "): twice its area is " << area2 << " m^2 for a longest edge of " << std::sqrt(longest2) << " m)";
      return out.str();
    }
  }
  return std::nullopt;
}

Surface weld(std::string name, const std::vector<std::array<Vec3, 3>>& soup) {
  Surface s;
  s.name = std::move(name);
  // Keyed by the bits (a NaN is its own vertex, never equal to another), -0 taken as +0.
  std::map<std::array<std::uint64_t, 3>, std::uint32_t> index;
  auto key = [](const Vec3& v) {
    std::array<std::uint64_t, 3> k;
    for (int a = 0; a < 3; ++a) {
      const double x = v[a] + 0.0;
      std::memcpy(&k[a], &x, sizeof x);
    }
    return k;
  };
  s.triangles.reserve(soup.size());
  for (const auto& corners : soup) {
    Triangle tri;
    for (int k = 0; k < 3; ++k) {
      const Vec3& v = corners[k];
      const auto [it, added] = index.emplace(key(v), static_cast<std::uint32_t>(s.vertices.size()));
      if (added) s.vertices.push_back(v);
      tri[k] = it->second;
    }
    s.triangles.push_back(tri);
  }
  return s;
}

std::array<Vec3, 2> bounds(const Surface& s) {
  constexpr double inf = std::numeric_limits<double>::infinity();
  std::array<Vec3, 2> b{Vec3::Constant(inf), Vec3::Constant(-inf)};
  for (const Vec3& v : s.vertices) {
    b[0] = b[0].cwiseMin(v);
    b[1] = b[1].cwiseMax(v);
  }
  return b;
}

Surface box_surface(std::string name, const Vec3& lo, const Vec3& hi) {
  Surface s;
  s.name = std::move(name);
  for (int k = 0; k < 8; ++k)
    s.vertices.emplace_back(k & 1 ? hi.x() : lo.x(), k & 2 ? hi.y() : lo.y(), k & 4 ? hi.z() : lo.z());
  // Corners by bits (x, y, z); each face as two triangles, counter-clockwise seen from outside.
  const std::uint32_t quads[6][4] = {
      {0, 4, 6, 2},  // x = lo, normal -x
      {1, 3, 7, 5},  // x = hi, +x
      {0, 1, 5, 4},  // y = lo, -y
      {2, 6, 7, 3},  // y = hi, +y
      {0, 2, 3, 1},  // z = lo, -z
      {4, 5, 7, 6},  // z = hi, +z
  };
  for (const auto& q : quads) {
    s.triangles.push_back({q[0], q[1], q[2]});
    s.triangles.push_back({q[0], q[2], q[3]});
  }
  return s;
}

}  // namespace geom
