// Linked-cell neighbour search for spheres in an axis-aligned box with optional periodic axes.
//
// Cells have an edge of at least `min_cell_size` (the caller passes the largest diameter plus any
// contact margin), so every pair closer than that lies in the same or in adjacent cells. Each cell
// keeps a list of its distinct adjacent cells with a larger index ("forward" neighbours, periodic
// wrap included); a pair is visited once: within a cell as (a, b > a), across cells through the
// forward list of the smaller cell index. Deduplicating the forward list makes domains with one or
// two cells along an axis (where -1 and +1 wrap to the same cell) safe. Particles outside the box
// along a non-periodic axis are clamped into the outer cells, which keeps adjacency intact.
//
// Binning is a counting sort (stable, O(N + cells)); after warm-up it does not allocate.
// Units: positions and sizes in m.
#pragma once

#include <Eigen/Core>

#include <array>
#include <cstdint>
#include <vector>

namespace dem {

class NeighborGrid {
 public:
  // (Re)builds the cell geometry. The cell count is capped near max(64, 8 n_particles) by growing
  // the cells, so a sparse system in a large box does not allocate a huge grid.
  void configure(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, const std::array<bool, 3>& periodic,
                 double min_cell_size, std::size_t n_particles);

  // Sorts the particles into cells.
  void bin(const std::vector<Eigen::Vector3d>& positions);

  // Calls visit(i, j) once for every unordered pair of particles in the same or adjacent cells.
  template <class Visit>
  void for_each_candidate_pair(Visit&& visit) const {
    const std::size_t n_cells = cell_start_.size() - 1;
    for (std::size_t c = 0; c < n_cells; ++c) {
      const std::uint32_t begin = cell_start_[c], end = cell_start_[c + 1];
      if (begin == end) continue;
      const std::uint32_t nb_begin = neighbor_start_[c], nb_end = neighbor_start_[c + 1];
      for (std::uint32_t a = begin; a < end; ++a) {
        const std::uint32_t i = cell_particles_[a];
        for (std::uint32_t b = a + 1; b < end; ++b) visit(i, cell_particles_[b]);
        for (std::uint32_t k = nb_begin; k < nb_end; ++k) {
          const std::uint32_t other = neighbor_cells_[k];
          for (std::uint32_t b = cell_start_[other]; b < cell_start_[other + 1]; ++b) {
            visit(i, cell_particles_[b]);
          }
        }
      }
    }
  }

  const std::array<int, 3>& cells_per_axis() const { return n_; }

 private:
  std::uint32_t cell_of(const Eigen::Vector3d& x) const;

  Eigen::Vector3d lo_{0, 0, 0};
  Eigen::Vector3d inv_cell_size_{1, 1, 1};
  std::array<int, 3> n_{1, 1, 1};
  std::vector<std::uint32_t> cell_start_{0, 0};      // CSR over cells, size cells + 1
  std::vector<std::uint32_t> cell_particles_;        // particle indices sorted by cell
  std::vector<std::uint32_t> particle_cell_;         // cell of each particle
  std::vector<std::uint32_t> neighbor_start_{0, 0};  // CSR of forward neighbour cells
  std::vector<std::uint32_t> neighbor_cells_;
};

}  // namespace dem
