// Fluid geometry of one lattice block: solid mask and the boundary tables the fast kernel uses.
//
// Streaming moves the population arriving at cell x along c_q from x - c_q (the in-place AA
// kernel of stream_collide.hpp does it on every other step, aa_layout.hpp has the slot rules). A
// *link* (x, q) is one whose source x - c_q is a solid cell or lies outside the domain across a
// wall face; half-way bounce-back then gives f_q(x, t+1) = f*_opp(q)(x, t).
// Every row (y, z) is cut into
//   - runs [x0, x1): consecutive fluid cells with the same link mask and no periodic wrap in x.
//     Each direction then reads one contiguous row: the shifted source row, or for a link the
//     cell's own opposite population (bounce-back). Streamed by plain loads, vectorised. Rows away
//     from walls are one run with mask 0; rows along a flat wall are one run too;
//   - dirty cells: fluid cells at x = 0 and nx - 1 (x-wrap or x-wall), each with its link mask,
//     gathered one by one.
// Solid cells belong to neither and get no work. Rows are independent (OpenMP over rows), and a
// later slab decomposition only has to cut the row range.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <vector>

#include "fluid/fluid.hpp"

namespace fluid {

struct CleanRun {
  std::int32_t x0, x1;      // [x0, x1)
  std::uint32_t link_mask;  // bit q set: the source of direction q is solid or outside (bounce back)
};
struct DirtyCell {
  std::int32_t x;
  std::uint32_t link_mask;  // bit q set: the source of direction q is solid or outside (bounce back)
};

struct Geometry {
  int nx = 0, ny = 0, nz = 0;
  std::array<bool, 3> periodic{true, true, true};
  std::int64_t cells = 0;
  std::int64_t fluid_cells = 0;
  std::vector<std::uint8_t> solid;      // cells flags, never empty (all zero = all fluid)
  std::vector<std::int64_t> run_begin;  // per row r = y + ny z, CSR into runs (rows + 1)
  std::vector<CleanRun> runs;
  std::vector<std::int64_t> dirty_begin;  // per row, CSR into dirty (rows + 1)
  std::vector<DirtyCell> dirty;

  std::int64_t rows() const { return static_cast<std::int64_t>(ny) * nz; }
  std::size_t table_bytes() const;
};

// The geometric part of check_setup: the sizes (each > 0, at most 1e12 cells) and the mask.
std::optional<SetupProblem> check_lattice_shape(const FluidSetup& setup);

// Validates the geometric part of setup (check_lattice_shape) and builds the tables. Throws
// std::invalid_argument naming the field.
Geometry build_geometry(const FluidSetup& setup);

// Link mask of cell (x, y, z): bit q set when the source x - c_q of direction q is a solid cell or
// lies beyond a wall face (the population then bounces back). Used by the tables above and by
// the IMB pass for covered cells.
std::uint32_t link_mask(const Geometry& g, int x, int y, int z);

// Modulo into [0, n).
inline int wrap_index(int i, int n) {
  int m = i % n;
  return m < 0 ? m + n : m;
}

}  // namespace fluid
