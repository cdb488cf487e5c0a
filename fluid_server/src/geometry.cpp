#include "geometry.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <utility>

#include "d3q19.hpp"

namespace fluid {

std::size_t Geometry::table_bytes() const {
  return solid.size() * sizeof(std::uint8_t) + (run_begin.size() + dirty_begin.size()) * sizeof(std::int64_t) +
         runs.size() * sizeof(CleanRun) + dirty.size() * sizeof(DirtyCell);
}

std::uint32_t link_mask(const Geometry& g, int x, int y, int z) {
  const int n[3] = {g.nx, g.ny, g.nz};
  std::uint32_t mask = 0;
  for (int q = 1; q < D3Q19::kQ; ++q) {
    int s[3] = {x - D3Q19::kC[q][0], y - D3Q19::kC[q][1], z - D3Q19::kC[q][2]};
    bool link = false;
    for (int a = 0; a < 3; ++a) {
      if (s[a] < 0 || s[a] >= n[a]) {
        if (!g.periodic[a]) link = true;              // wall on the domain face
        s[a] = s[a] < 0 ? s[a] + n[a] : s[a] - n[a];  // |c| <= 1: one period at most
      }
    }
    if (!link) {
      const std::int64_t nx = g.nx, ny = g.ny;
      const std::int64_t source = s[0] + nx * (s[1] + ny * s[2]);
      link = g.solid[static_cast<std::size_t>(source)] != 0;
    }
    if (link) mask |= 1u << q;
  }
  return mask;
}

std::optional<SetupProblem> check_lattice_shape(const FluidSetup& setup) {
  const std::pair<SetupField, const char*> axes[3] = {
      {SetupField::kNx, "nx"}, {SetupField::kNy, "ny"}, {SetupField::kNz, "nz"}};
  const int n[3] = {setup.nx, setup.ny, setup.nz};
  for (int a = 0; a < 3; ++a)
    if (n[a] <= 0) return SetupProblem{axes[a].first, axes[a].second, "must be positive, got " + std::to_string(n[a])};
  // In double first: the product of three ints can overflow int64.
  const double cells = double(setup.nx) * setup.ny * setup.nz;
  if (cells > 1e12)
    return SetupProblem{SetupField::kCells, "",
                        "nx*ny*nz = " + std::to_string(cells) + " cells is beyond any machine (at most 1e12)"};
  if (!setup.solid.empty() && double(setup.solid.size()) != cells)
    return SetupProblem{SetupField::kSolid, "solid",
                        "must be empty or hold nx*ny*nz = " + std::to_string(std::int64_t(cells)) + " flags, got " +
                            std::to_string(setup.solid.size())};
  return std::nullopt;
}

Geometry build_geometry(const FluidSetup& setup) {
  if (const auto problem = check_lattice_shape(setup)) throw std::invalid_argument(problem->message());
  Geometry g;
  g.nx = setup.nx;
  g.ny = setup.ny;
  g.nz = setup.nz;
  g.periodic = setup.periodic;
  g.cells = static_cast<std::int64_t>(g.nx) * g.ny * g.nz;
  g.solid.assign(static_cast<std::size_t>(g.cells), 0);
  for (std::size_t i = 0; i < setup.solid.size(); ++i) g.solid[i] = setup.solid[i] ? 1 : 0;

  g.run_begin.reserve(static_cast<std::size_t>(g.rows() + 1));
  g.dirty_begin.reserve(static_cast<std::size_t>(g.rows() + 1));
  for (int z = 0; z < g.nz; ++z) {
    for (int y = 0; y < g.ny; ++y) {
      g.run_begin.push_back(static_cast<std::int64_t>(g.runs.size()));
      g.dirty_begin.push_back(static_cast<std::int64_t>(g.dirty.size()));
      const std::int64_t row = static_cast<std::int64_t>(g.nx) * (y + static_cast<std::int64_t>(g.ny) * z);
      int run_start = -1;
      std::uint32_t run_mask = 0;
      for (int x = 0; x <= g.nx; ++x) {
        bool in_run = false;
        std::uint32_t mask = 0;
        if (x < g.nx && !g.solid[static_cast<std::size_t>(row + x)]) {
          ++g.fluid_cells;
          mask = link_mask(g, x, y, z);
          const bool wraps_x = (x == 0 || x == g.nx - 1);  // x - c_qx leaves [0, nx) for some q
          if (wraps_x) g.dirty.push_back({x, mask});
          in_run = !wraps_x;
        }
        if (run_start >= 0 && (!in_run || mask != run_mask)) {
          g.runs.push_back({run_start, x, run_mask});
          run_start = -1;
        }
        if (in_run && run_start < 0) {
          run_start = x;
          run_mask = mask;
        }
      }
    }
  }
  g.run_begin.push_back(static_cast<std::int64_t>(g.runs.size()));
  g.dirty_begin.push_back(static_cast<std::int64_t>(g.dirty.size()));
  return g;
}

namespace {
void check_mask(std::vector<std::uint8_t>& solid, int nx, int ny, int nz) {
  if (nx <= 0 || ny <= 0 || nz <= 0) throw std::invalid_argument("solid mask: nx, ny, nz must be positive");
  const std::size_t cells = static_cast<std::size_t>(nx) * ny * nz;
  if (solid.empty()) solid.assign(cells, 0);
  if (solid.size() != cells) throw std::invalid_argument("solid mask must hold nx*ny*nz flags");
}
}  // namespace

// An empty mask is first resized to nx*ny*nz fluid cells; a box is closed (lo <= c <= hi).
void mark_solid_box(std::vector<std::uint8_t>& solid, int nx, int ny, int nz, const std::array<double, 3>& lo,
                    const std::array<double, 3>& hi) {
  for (int a = 0; a < 3; ++a)
    if (std::isnan(lo[a]) || std::isnan(hi[a])) throw std::invalid_argument("solid box: a corner is NaN");
  check_mask(solid, nx, ny, nz);
  for (int z = 0; z < nz; ++z)
    for (int y = 0; y < ny; ++y)
      for (int x = 0; x < nx; ++x) {
        const double c[3] = {x + 0.5, y + 0.5, z + 0.5};
        bool inside = true;
        for (int a = 0; a < 3; ++a) inside = inside && lo[a] <= c[a] && c[a] <= hi[a];
        if (inside)
          solid[static_cast<std::size_t>(x + static_cast<std::int64_t>(nx) * (y + static_cast<std::int64_t>(ny) * z))] =
              1;
      }
}

// The unit normal: divided by its largest |component| first (components in [-1, 1], the largest
// +-1: nothing overflows or underflows to zero), then by that vector's length (in [1, sqrt 3]).
// With a finite point and |n| = 1 each term of (c - point) . n is finite, and when the sum
// overflows the term left is smaller than the partial sum: the sign, all that is used, is right.
void mark_solid_halfspace(std::vector<std::uint8_t>& solid, int nx, int ny, int nz, const std::array<double, 3>& point,
                          const std::array<double, 3>& normal) {
  const double largest = std::max({std::abs(normal[0]), std::abs(normal[1]), std::abs(normal[2])});
  if (!std::isfinite(largest) || !(largest > 0))
    throw std::invalid_argument("solid half-space: the normal must be finite and non-zero");
  for (double p : point)
    if (!std::isfinite(p)) throw std::invalid_argument("solid half-space: the point must be finite");
  double n[3];
  for (int a = 0; a < 3; ++a) n[a] = normal[a] / largest;
  const double length = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
  for (double& v : n) v /= length;
  check_mask(solid, nx, ny, nz);
  for (int z = 0; z < nz; ++z)
    for (int y = 0; y < ny; ++y)
      for (int x = 0; x < nx; ++x) {
        const double c[3] = {x + 0.5, y + 0.5, z + 0.5};
        double d = 0;
        for (int a = 0; a < 3; ++a) d += (c[a] - point[a]) * n[a];
        if (d < 0)
          solid[static_cast<std::size_t>(x + static_cast<std::int64_t>(nx) * (y + static_cast<std::int64_t>(ny) * z))] =
              1;
      }
}

}  // namespace fluid
