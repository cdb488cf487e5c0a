#include "neighbor_grid.hpp"

#include <algorithm>
#include <cmath>

namespace dem {

void NeighborGrid::configure(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, const std::array<bool, 3>& periodic,
                             double min_cell_size, std::size_t n_particles) {
  const Eigen::Vector3d length = hi - lo;
  const double max_cells = std::max(64.0, 8.0 * static_cast<double>(n_particles));
  double cell = min_cell_size > 0 ? min_cell_size : length.maxCoeff();
  for (;;) {
    double total = 1;
    for (int d = 0; d < 3; ++d) {
      n_[d] = static_cast<int>(std::clamp(std::floor(length[d] / cell), 1.0, 1e6));
      total *= n_[d];
    }
    if (total <= max_cells) break;
    cell *= 1.25;
  }
  lo_ = lo;
  for (int d = 0; d < 3; ++d) inv_cell_size_[d] = n_[d] / length[d];  // cell edge L/n >= cell

  const std::size_t n_cells = static_cast<std::size_t>(n_[0]) * n_[1] * n_[2];
  cell_start_.assign(n_cells + 1, 0);
  neighbor_start_.assign(n_cells + 1, 0);
  neighbor_cells_.clear();
  neighbor_cells_.reserve(n_cells * 13);
  for (int z = 0; z < n_[2]; ++z) {
    for (int y = 0; y < n_[1]; ++y) {
      for (int x = 0; x < n_[0]; ++x) {
        const std::uint32_t c = static_cast<std::uint32_t>((z * n_[1] + y) * n_[0] + x);
        const std::size_t first = neighbor_cells_.size();
        for (int dz = -1; dz <= 1; ++dz) {
          for (int dy = -1; dy <= 1; ++dy) {
            for (int dx = -1; dx <= 1; ++dx) {
              std::array<int, 3> q{x + dx, y + dy, z + dz};
              bool inside = true;
              for (int d = 0; d < 3; ++d) {
                if (q[d] < 0 || q[d] >= n_[d]) {
                  if (!periodic[d]) {
                    inside = false;
                    break;
                  }
                  q[d] = (q[d] + n_[d]) % n_[d];
                }
              }
              if (!inside) continue;
              const std::uint32_t other = static_cast<std::uint32_t>((q[2] * n_[1] + q[1]) * n_[0] + q[0]);
              if (other <= c) continue;  // self and backward cells are visited from the other side
              if (std::find(neighbor_cells_.begin() + static_cast<std::ptrdiff_t>(first), neighbor_cells_.end(),
                            other) != neighbor_cells_.end()) {
                continue;  // the same cell reached through two wrapped offsets
              }
              neighbor_cells_.push_back(other);
            }
          }
        }
        neighbor_start_[c + 1] = static_cast<std::uint32_t>(neighbor_cells_.size());
      }
    }
  }
}

std::uint32_t NeighborGrid::cell_of(const Eigen::Vector3d& x) const {
  std::uint32_t idx[3];
  for (int d = 0; d < 3; ++d) {
    double f = std::floor((x[d] - lo_[d]) * inv_cell_size_[d]);
    if (!(f >= 0)) f = 0;  // also catches NaN
    if (f > n_[d] - 1) f = n_[d] - 1;
    idx[d] = static_cast<std::uint32_t>(f);
  }
  return (idx[2] * static_cast<std::uint32_t>(n_[1]) + idx[1]) * static_cast<std::uint32_t>(n_[0]) + idx[0];
}

void NeighborGrid::bin(const std::vector<Eigen::Vector3d>& positions) {
  const std::size_t n = positions.size();
  particle_cell_.resize(n);
  cell_particles_.resize(n);
  std::fill(cell_start_.begin(), cell_start_.end(), 0u);
  for (std::size_t i = 0; i < n; ++i) {
    const std::uint32_t c = cell_of(positions[i]);
    particle_cell_[i] = c;
    ++cell_start_[c + 1];
  }
  for (std::size_t c = 1; c < cell_start_.size(); ++c) cell_start_[c] += cell_start_[c - 1];
  // Fill in index order; cell_start_[c] is used as the running insertion point and restored after.
  for (std::size_t i = 0; i < n; ++i) {
    cell_particles_[cell_start_[particle_cell_[i]]++] = static_cast<std::uint32_t>(i);
  }
  for (std::size_t c = cell_start_.size() - 1; c > 0; --c) cell_start_[c] = cell_start_[c - 1];
  cell_start_[0] = 0;
}

}  // namespace dem
