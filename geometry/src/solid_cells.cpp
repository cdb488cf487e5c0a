#include "geometry/solid_cells.hpp"

#include "geometry/closest_point.hpp"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>

namespace geom {

namespace {

constexpr double kBandCells = 2.0;  // half-width of the band, cells (dx/2 would do, see the header)

// A cell's state: outside the band and not yet reached, fluid side, solid side, or in the region
// being flooded. kFluid and kSolid are bits: their union says a region touches both sides.
enum : std::uint8_t { kOpen = 0, kFluid = 1, kSolid = 2, kPending = 3 };

struct Lattice {
  std::array<std::int64_t, 3> n;
  Vec3 origin;
  double dx;
  std::array<bool, 3> periodic;

  std::int64_t cells() const { return n[0] * n[1] * n[2]; }
  std::int64_t index(std::int64_t i, std::int64_t j, std::int64_t k) const { return i + n[0] * (j + n[1] * k); }
  std::array<std::int64_t, 3> cell(std::int64_t index) const {
    return {index % n[0], (index / n[0]) % n[1], index / (n[0] * n[1])};
  }
  // The centre of cell (i, j, k), unwrapped: an index beyond the lattice on a periodic axis
  // stands for the periodic image of a cell.
  Vec3 centre(std::int64_t i, std::int64_t j, std::int64_t k) const {
    return origin + dx * Vec3(double(i) + 0.5, double(j) + 0.5, double(k) + 0.5);
  }
  std::int64_t wrap(std::int64_t i, int axis) const {
    const std::int64_t m = i % n[axis];
    return m < 0 ? m + n[axis] : m;
  }
};

// Angle-weighted pseudonormals of a welded surface (Baerentzen & Aanaes 2005).
struct Normals {
  std::vector<Vec3> face;                 // unit normals
  std::vector<std::array<Vec3, 3>> edge;  // per triangle, edges AB, BC, CA: sum of the faces' normals
  std::vector<Vec3> vertex;               // sum of the incident faces' normals times their angle there
};

Normals pseudonormals(const Surface& s) {
  Normals nm;
  const std::size_t nt = s.triangles.size();
  nm.face.resize(nt);
  nm.edge.resize(nt);
  nm.vertex.assign(s.vertices.size(), Vec3::Zero());
  struct EdgeRef {
    std::uint64_t key;  // the end vertices' indices, smaller first
    std::uint32_t triangle;
    int local;  // 0 AB, 1 BC, 2 CA
  };
  std::vector<EdgeRef> edges;
  edges.reserve(3 * nt);
  for (std::size_t t = 0; t < nt; ++t) {
    const Triangle& tri = s.triangles[t];
    const Vec3 n =
        (s.vertices[tri[1]] - s.vertices[tri[0]]).cross(s.vertices[tri[2]] - s.vertices[tri[0]]).normalized();
    nm.face[t] = n;
    for (int k = 0; k < 3; ++k) {
      const std::uint64_t v0 = tri[k], v1 = tri[(k + 1) % 3];
      edges.push_back({std::min(v0, v1) << 32 | std::max(v0, v1), static_cast<std::uint32_t>(t), k});
      const Vec3 e1 = s.vertices[tri[(k + 1) % 3]] - s.vertices[tri[k]];
      const Vec3 e2 = s.vertices[tri[(k + 2) % 3]] - s.vertices[tri[k]];
      nm.vertex[tri[k]] += std::atan2(e1.cross(e2).norm(), e1.dot(e2)) * n;
    }
  }
  std::sort(edges.begin(), edges.end(), [](const EdgeRef& a, const EdgeRef& b) { return a.key < b.key; });
  for (std::size_t g = 0; g < edges.size();) {
    std::size_t end = g;
    Vec3 sum = Vec3::Zero();
    for (; end < edges.size() && edges[end].key == edges[g].key; ++end) sum += nm.face[edges[end].triangle];
    for (; g < end; ++g) nm.edge[edges[g].triangle][edges[g].local] = sum;
  }
  return nm;
}

// (p - q) . N for the feature f of triangle t that holds p's closest point, q a point of that
// feature (the corners as given, possibly a periodic image): > 0 on the fluid side.
double side_value(const Vec3& p, const std::array<Vec3, 3>& corner, const Triangle& tri, std::size_t t,
                  const Normals& nm, Feature f) {
  switch (f) {
    case Feature::kFace:
      return (p - corner[0]).dot(nm.face[t]);
    case Feature::kEdgeAB:
      return (p - corner[0]).dot(nm.edge[t][0]);
    case Feature::kEdgeBC:
      return (p - corner[1]).dot(nm.edge[t][1]);
    case Feature::kEdgeCA:
      return (p - corner[2]).dot(nm.edge[t][2]);
    case Feature::kVertexA:
      return (p - corner[0]).dot(nm.vertex[tri[0]]);
    case Feature::kVertexB:
      return (p - corner[1]).dot(nm.vertex[tri[1]]);
    case Feature::kVertexC:
      return (p - corner[2]).dot(nm.vertex[tri[2]]);
  }
  return 0;
}

std::array<Vec3, 3> corners(const Surface& s, const Triangle& tri) {
  return {s.vertices[tri[0]], s.vertices[tri[1]], s.vertices[tri[2]]};
}

struct Band {
  std::vector<double> dist2;       // squared distance to the nearest triangle; +inf outside the band
  std::vector<std::uint8_t> side;  // kOpen outside the band, else kFluid or kSolid
};

// The cells (unwrapped indices) whose centres lie in [lo - r, hi + r] on `axis`, clipped to the
// lattice on a non-periodic axis; false when there are none.
bool axis_range(const Lattice& L, int axis, double lo, double hi, double r, std::array<std::int64_t, 2>& range) {
  double f0 = std::ceil((lo - r - L.origin[axis]) / L.dx - 0.5);
  double f1 = std::floor((hi + r - L.origin[axis]) / L.dx - 0.5);
  if (!L.periodic[axis]) {
    f0 = std::max(f0, 0.0);
    f1 = std::min(f1, double(L.n[axis] - 1));
  }
  if (!(f0 <= f1)) return false;
  if (f1 - f0 > 1e9) throw std::invalid_argument("mark_solid_surfaces: a triangle spans more than 1e9 cells");
  range = {static_cast<std::int64_t>(f0), static_cast<std::int64_t>(f1)};
  return true;
}

// On a periodic axis, moves the triangle by whole periods so that its lowest corner lies in the
// lattice (the unwrapped index range then starts within a band width of 0); its bounds after.
void into_lattice(const Lattice& L, std::array<Vec3, 3>& c, Vec3& lo, Vec3& hi) {
  lo = c[0].cwiseMin(c[1]).cwiseMin(c[2]);
  hi = c[0].cwiseMax(c[1]).cwiseMax(c[2]);
  for (int a = 0; a < 3; ++a) {
    if (!L.periodic[a]) continue;
    const double period = double(L.n[a]) * L.dx;
    const double shift = -std::floor((lo[a] - L.origin[a]) / period) * period;
    for (Vec3& v : c) v[a] += shift;
    lo[a] += shift;
    hi[a] += shift;
  }
}

// Step 1 for one triangle: the cells within the band radius of it or of its periodic images.
void scan_triangle(const Lattice& L, const Surface& s, const Normals& nm, std::size_t t, Band& band) {
  const Triangle& tri = s.triangles[t];
  std::array<Vec3, 3> c = corners(s, tri);
  Vec3 lo, hi;
  into_lattice(L, c, lo, hi);
  const double r = kBandCells * L.dx, r2 = r * r;
  std::array<std::array<std::int64_t, 2>, 3> range;
  for (int a = 0; a < 3; ++a)
    if (!axis_range(L, a, lo[a], hi[a], r, range[a])) return;
  const Vec3& n = nm.face[t];
  for (std::int64_t k = range[2][0]; k <= range[2][1]; ++k)
    for (std::int64_t j = range[1][0]; j <= range[1][1]; ++j)
      for (std::int64_t i = range[0][0]; i <= range[0][1]; ++i) {
        const Vec3 p = L.centre(i, j, k);
        if (std::abs((p - c[0]).dot(n)) > r) continue;  // the plane already is too far
        const ClosestPoint q = closest_point_on_triangle(p, c[0], c[1], c[2]);
        const double d2 = (p - q.point).squaredNorm();
        if (d2 > r2) continue;
        const std::int64_t cell = L.index(L.wrap(i, 0), L.wrap(j, 1), L.wrap(k, 2));
        if (!(d2 < band.dist2[cell])) continue;  // ties: the first triangle met keeps the cell
        band.dist2[cell] = d2;
        band.side[cell] = side_value(p, c, tri, t, nm, q.feature) > 0 ? kFluid : kSolid;
      }
}

struct Nearest {
  double dist2 = std::numeric_limits<double>::infinity();
  std::uint8_t side = kFluid;  // no surface at all: fluid
  std::size_t surface = 0;
};

// The side of p from every triangle of every surface (no periodic images): for regions no band
// reaches, and for messages.
Nearest nearest(const Vec3& p, const std::vector<Surface>& surfaces, const std::vector<Normals>& normals) {
  Nearest best;
  for (std::size_t s = 0; s < surfaces.size(); ++s)
    for (std::size_t t = 0; t < surfaces[s].triangles.size(); ++t) {
      const Triangle& tri = surfaces[s].triangles[t];
      const std::array<Vec3, 3> c = corners(surfaces[s], tri);
      const ClosestPoint q = closest_point_on_triangle(p, c[0], c[1], c[2]);
      const double d2 = (p - q.point).squaredNorm();
      if (!(d2 < best.dist2)) continue;
      best = {d2, side_value(p, c, tri, t, normals[s], q.feature) > 0 ? kFluid : kSolid, s};
    }
  return best;
}

std::string cell_name(const Lattice& L, std::int64_t index) {
  const auto c = L.cell(index);
  return "(" + std::to_string(c[0]) + ", " + std::to_string(c[1]) + ", " + std::to_string(c[2]) + ")";
}

[[noreturn]] void refuse_region(const Lattice& L, std::int64_t start, const std::array<std::int64_t, 3>& witness,
                                const std::vector<Surface>& surfaces, const std::vector<Normals>& normals) {
  auto surface_at = [&](std::int64_t cell) {
    const auto c = L.cell(cell);
    return "\"" + surfaces[nearest(L.centre(c[0], c[1], c[2]), surfaces, normals).surface].name + "\"";
  };
  throw std::invalid_argument(
      "mark_solid_surfaces: the cells around cell " + cell_name(L, start) +
      ", away from the walls, touch the fluid side of surface " + surface_at(witness[kFluid]) + " at cell " +
      cell_name(L, witness[kFluid]) + " and the solid side of surface " + surface_at(witness[kSolid]) + " at cell " +
      cell_name(L, witness[kSolid]) +
      ": a surface that ends inside the box has no side beyond its edge (open surfaces must end on the box faces, "
      "or close with the others)");
}

// Step 2: every region of cells outside the band takes the side of the band cells it touches.
void flood_outside_band(const Lattice& L, Band& band, const std::vector<Surface>& surfaces,
                        const std::vector<Normals>& normals) {
  std::vector<std::int64_t> region;
  for (std::int64_t start = 0; start < L.cells(); ++start) {
    if (band.side[start] != kOpen) continue;
    region.assign(1, start);
    band.side[start] = kPending;
    std::uint8_t seen = 0;
    std::array<std::int64_t, 3> witness{-1, -1, -1};  // a band cell of each side met
    for (std::size_t head = 0; head < region.size(); ++head) {
      const std::array<std::int64_t, 3> c = L.cell(region[head]);
      for (int a = 0; a < 3; ++a)
        for (const int step : {-1, 1}) {
          std::array<std::int64_t, 3> nb = c;
          nb[a] += step;
          if (nb[a] < 0 || nb[a] >= L.n[a]) {
            if (!L.periodic[a]) continue;
            nb[a] = L.wrap(nb[a], a);
          }
          const std::int64_t cell = L.index(nb[0], nb[1], nb[2]);
          const std::uint8_t s = band.side[cell];
          if (s == kOpen) {
            band.side[cell] = kPending;
            region.push_back(cell);
          } else if (s != kPending) {
            seen |= s;
            if (witness[s] < 0) witness[s] = cell;
          }
        }
    }
    std::uint8_t side = seen;
    if (seen == 0) {
      const auto c = L.cell(start);
      side = nearest(L.centre(c[0], c[1], c[2]), surfaces, normals).side;
    } else if (seen == (kFluid | kSolid)) {
      refuse_region(L, start, witness, surfaces, normals);
    }
    for (const std::int64_t cell : region) band.side[cell] = side;
  }
}

// The lattice and the surfaces (`solid`: the mask, resized when empty; null: no mask).
void check_arguments(std::vector<std::uint8_t>* solid, int nx, int ny, int nz, const Vec3& origin, double dx,
                     const std::vector<Surface>& surfaces) {
  if (nx <= 0 || ny <= 0 || nz <= 0) throw std::invalid_argument("mark_solid_surfaces: nx, ny, nz must be positive");
  if (!(dx > 0) || !std::isfinite(dx))
    throw std::invalid_argument("mark_solid_surfaces: dx must be positive and finite");
  if (!origin.allFinite()) throw std::invalid_argument("mark_solid_surfaces: the origin must be finite");
  const std::size_t cells = static_cast<std::size_t>(nx) * static_cast<std::size_t>(ny) * static_cast<std::size_t>(nz);
  if (solid && solid->empty()) solid->assign(cells, 0);
  if (solid && solid->size() != cells)
    throw std::invalid_argument("mark_solid_surfaces: the mask must hold nx*ny*nz flags");
  for (const Surface& s : surfaces)
    if (const auto problem = surface_problem(s))
      throw std::invalid_argument("mark_solid_surfaces: surface \"" + s.name + "\": " + *problem);
}

}  // namespace

void mark_solid_surfaces(std::vector<std::uint8_t>& solid, int nx, int ny, int nz, const Vec3& origin, double dx,
                         const std::vector<Surface>& surfaces, std::array<bool, 3> periodic) {
  check_arguments(&solid, nx, ny, nz, origin, dx, surfaces);
  const Lattice L{{nx, ny, nz}, origin, dx, periodic};
  std::vector<Normals> normals;
  normals.reserve(surfaces.size());
  for (const Surface& s : surfaces) normals.push_back(pseudonormals(s));
  Band band;
  band.dist2.assign(static_cast<std::size_t>(L.cells()), std::numeric_limits<double>::infinity());
  band.side.assign(static_cast<std::size_t>(L.cells()), kOpen);
  for (std::size_t s = 0; s < surfaces.size(); ++s)
    for (std::size_t t = 0; t < surfaces[s].triangles.size(); ++t) scan_triangle(L, surfaces[s], normals[s], t, band);
  flood_outside_band(L, band, surfaces, normals);
  for (std::size_t cell = 0; cell < solid.size(); ++cell)
    if (band.side[cell] == kSolid) solid[cell] = 1;
}

namespace {

// A triangle near a cell: the surface, the triangle and its corners moved by whole periods.
struct Near {
  std::uint32_t surface, triangle;
  std::array<Vec3, 3> corner;
};

// Every cell within `reach` of each triangle (and its periodic images), with the triangle.
std::vector<std::pair<std::int64_t, Near>> cells_near_triangles(const Lattice& L, const std::vector<Surface>& surfaces,
                                                                double reach) {
  std::vector<std::pair<std::int64_t, Near>> out;
  for (std::size_t s = 0; s < surfaces.size(); ++s)
    for (std::size_t t = 0; t < surfaces[s].triangles.size(); ++t) {
      std::array<Vec3, 3> c = corners(surfaces[s], surfaces[s].triangles[t]);
      Vec3 lo, hi;
      into_lattice(L, c, lo, hi);
      std::array<std::array<std::int64_t, 2>, 3> range;
      bool any = true;
      for (int a = 0; a < 3; ++a) any = any && axis_range(L, a, lo[a], hi[a], reach, range[a]);
      if (!any) continue;
      for (std::int64_t k = range[2][0]; k <= range[2][1]; ++k)
        for (std::int64_t j = range[1][0]; j <= range[1][1]; ++j)
          for (std::int64_t i = range[0][0]; i <= range[0][1]; ++i) {
            const Vec3 p = L.centre(i, j, k);
            const ClosestPoint q = closest_point_on_triangle(p, c[0], c[1], c[2]);
            if ((p - q.point).squaredNorm() > reach * reach) continue;
            // The corners as seen from the wrapped cell: shift them by the wrap.
            const Vec3 wrapped = L.centre(L.wrap(i, 0), L.wrap(j, 1), L.wrap(k, 2));
            Near n{static_cast<std::uint32_t>(s), static_cast<std::uint32_t>(t), c};
            for (Vec3& v : n.corner) v += wrapped - p;
            out.push_back({L.index(L.wrap(i, 0), L.wrap(j, 1), L.wrap(k, 2)), n});
          }
    }
  std::stable_sort(out.begin(), out.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  return out;
}

}  // namespace

std::vector<CellFraction> cut_cell_fractions(int nx, int ny, int nz, const Vec3& origin, double dx,
                                             const std::vector<Surface>& surfaces, std::array<bool, 3> periodic,
                                             int points) {
  check_arguments(nullptr, nx, ny, nz, origin, dx, surfaces);
  if (points < 1 || points > 32) throw std::invalid_argument("cut_cell_fractions: points must be in [1, 32]");
  const Lattice L{{nx, ny, nz}, origin, dx, periodic};
  std::vector<Normals> normals;
  normals.reserve(surfaces.size());
  for (const Surface& s : surfaces) normals.push_back(pseudonormals(s));
  const double half_diagonal = 0.5 * std::sqrt(3.0) * dx;
  const auto nearby = cells_near_triangles(L, surfaces, 3 * half_diagonal);
  std::vector<CellFraction> out;
  for (std::size_t g = 0; g < nearby.size();) {
    std::size_t end = g;
    while (end < nearby.size() && nearby[end].first == nearby[g].first) ++end;
    const auto c = L.cell(nearby[g].first);
    const Vec3 centre = L.centre(c[0], c[1], c[2]);
    bool cut = false;  // some triangle within half a diagonal of the centre
    for (std::size_t e = g; e < end && !cut; ++e) {
      const auto& k = nearby[e].second.corner;
      cut = (centre - closest_point_on_triangle(centre, k[0], k[1], k[2]).point).norm() <= half_diagonal;
    }
    if (cut) {
      int solid = 0;
      for (int sz = 0; sz < points; ++sz)
        for (int sy = 0; sy < points; ++sy)
          for (int sx = 0; sx < points; ++sx) {
            const Vec3 p =
                centre + dx * Vec3((sx + 0.5) / points - 0.5, (sy + 0.5) / points - 0.5, (sz + 0.5) / points - 0.5);
            double best = std::numeric_limits<double>::infinity(), side = 1;
            for (std::size_t e = g; e < end; ++e) {
              const Near& n = nearby[e].second;
              const ClosestPoint q = closest_point_on_triangle(p, n.corner[0], n.corner[1], n.corner[2]);
              const double d2 = (p - q.point).squaredNorm();
              if (!(d2 < best)) continue;  // ties: the first triangle met, as mark_solid_surfaces
              best = d2;
              side = side_value(p, n.corner, surfaces[n.surface].triangles[n.triangle], n.triangle, normals[n.surface],
                                q.feature);
            }
            solid += side > 0 ? 0 : 1;
          }
      out.push_back({nearby[g].first, double(solid) / (points * points * points)});
    }
    g = end;
  }
  return out;
}

}  // namespace geom
