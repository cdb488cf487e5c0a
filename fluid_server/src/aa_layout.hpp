// Index rules of the in-place AA streaming pattern (stream_collide.hpp explains the pattern):
// where, in the one population array A[p * stride + cell], a cell finds the inputs of the next
// step and its stored post-collision populations, in either of the two layouts the array
// alternates between. Shared by the fast kernel, the IMB pass (imb.hpp) and the state access of
// LatticeSolver (lattice.cpp).
#pragma once

#include <cstdint>

#include "d3q19.hpp"
#include "geometry.hpp"

namespace fluid {

// The layout of the one population array (see above).
enum class AaLayout { kCollided, kStreamed };

// Conditional wrap of an index at most one period off [0, n).
inline int wrap_once(int i, int n) { return i < 0 ? i + n : (i >= n ? i - n : i); }

// Offset in A of the neighbour-step slot S_p of fluid cell (x, y, z) with link mask `mask`.
inline std::int64_t neighbour_slot(const Geometry& g, std::int64_t stride, int x, int y, int z, std::int64_t cell,
                                   int p, std::uint32_t mask) {
  if (mask & (1u << p)) return p * stride + cell;
  const int xs = wrap_once(x - D3Q19::kC[p][0], g.nx), ys = wrap_once(y - D3Q19::kC[p][1], g.ny),
            zs = wrap_once(z - D3Q19::kC[p][2], g.nz);
  return D3Q19::opposite(p) * stride + xs +
         static_cast<std::int64_t>(g.nx) * (ys + static_cast<std::int64_t>(g.ny) * zs);
}

// Offset of the slot that feeds direction p of this step's collision, for either layout.
inline std::int64_t input_slot(const Geometry& g, AaLayout layout, std::int64_t stride, int x, int y, int z,
                               std::int64_t cell, int p, std::uint32_t mask) {
  return layout == AaLayout::kStreamed ? p * stride + cell : neighbour_slot(g, stride, x, y, z, cell, p, mask);
}

// Offset of the stored post-collision f*_q of fluid cell (x, y, z) in either layout.
inline std::int64_t state_slot(const Geometry& g, AaLayout layout, std::int64_t stride, int x, int y, int z,
                               std::int64_t cell, int q, std::uint32_t mask) {
  const int p = D3Q19::opposite(q);
  return layout == AaLayout::kCollided ? p * stride + cell : neighbour_slot(g, stride, x, y, z, cell, p, mask);
}

// Rows per block of the in-place sweep (stream_collide_aa): the unit in which it hands finished
// rows to the covered cells' scatter (imb.hpp).
inline constexpr int kRowBlock = 16;

}  // namespace fluid
