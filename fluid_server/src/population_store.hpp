// The populations of a lattice and what is read from them: ONE array A of kQ blocks of `stride`
// values, block p holding slot p of all cells in C order; stride = cells rounded up to 64 bytes
// plus a small pad that staggers the 19 streams across 4 KiB pages (no aliasing between the
// blocks). Streaming is in place (AA pattern, stream_collide.hpp), so the array alternates
// between two layouts; the readers here turn it into the canonical f*_q of the latest step:
// cell moments, the fluid's density and velocity, its health, its mass.
#pragma once

#include <cstdint>
#include <cstdlib>
#include <memory>

#include "aa_layout.hpp"
#include "d3q19.hpp"
#include "fluid/fluid.hpp"
#include "geometry.hpp"

namespace fluid {

// Calls f(x, y, z, cell, link_mask) for every fluid cell of row r (its runs, then its dirty cells).
template <class F>
inline void for_each_fluid_cell(const Geometry& g, std::int64_t r, F&& f) {
  const int y = static_cast<int>(r % g.ny), z = static_cast<int>(r / g.ny);
  const std::int64_t row = r * g.nx;
  for (std::int64_t k = g.run_begin[r]; k < g.run_begin[r + 1]; ++k)
    for (int x = g.runs[k].x0; x < g.runs[k].x1; ++x) f(x, y, z, row + x, g.runs[k].link_mask);
  for (std::int64_t k = g.dirty_begin[r]; k < g.dirty_begin[r + 1]; ++k)
    f(g.dirty[k].x, y, z, row + g.dirty[k].x, g.dirty[k].link_mask);
}

template <class Real>
class PopulationStore {
 public:
  // `geometry` outlives the store; `force` is the lattice body force (the Guo shift of u);
  // readers run on `threads` threads.
  PopulationStore(const Geometry& geometry, const double (&force)[3], int threads);

  Real* data() { return storage_.get(); }
  const Real* data() const { return storage_.get(); }
  std::int64_t stride() const { return stride_; }
  AaLayout layout() const { return layout_; }
  // After an in-place sweep: the array holds the other layout.
  void flip_layout() { layout_ = layout_ == AaLayout::kCollided ? AaLayout::kStreamed : AaLayout::kCollided; }
  std::size_t bytes() const { return static_cast<std::size_t>(D3Q19::kQ * stride_) * sizeof(Real); }

  // Calls put(q, cell, f*_q) for every cell and direction (fluid cells in the current layout,
  // solid cells from the kCollided slots they keep); parallel over rows.
  template <class Put>
  void read_canonical(Put&& put) const;
  // Stores the canonical populations get(q, cell) of every cell in layout kCollided.
  template <class Get>
  void write_canonical(Get&& get);

  // rho and u (Guo-shifted) of fluid cell (x, y, z) with link mask `mask` from the stored
  // post-collision populations.
  void cell_moments(int x, int y, int z, std::int64_t cell, std::uint32_t mask, double& rho, double (&u)[3]) const;
  // Density, velocity and the walls' solid fraction of every cell into out (sized by the
  // caller): fluid cells from their moments (solid fraction 0), solid cells rho_solid, 0 and 1.
  void cell_fields(Fields& out, double rho_solid) const;
  // One pass over the lattice for the instability checks.
  Health health() const;
  double total_mass() const;

 private:
  struct FreeDeleter {
    void operator()(Real* p) const { std::free(p); }
  };
  const Geometry& g_;
  double force_[3];
  int threads_;
  std::int64_t stride_ = 0;
  std::unique_ptr<Real[], FreeDeleter> storage_;
  AaLayout layout_ = AaLayout::kCollided;
};

template <class Real>
template <class Put>
void PopulationStore<Real>::read_canonical(Put&& put) const {
  const Real* a = storage_.get();
  const std::int64_t rows = g_.rows(), nx = g_.nx;
  const AaLayout layout = layout_;
#pragma omp parallel for schedule(static) num_threads(threads_)
  for (std::int64_t r = 0; r < rows; ++r) {
    for (std::int64_t c = r * nx; c < (r + 1) * nx; ++c)
      if (layout == AaLayout::kCollided || g_.solid[c])
        for (int q = 0; q < D3Q19::kQ; ++q) put(q, c, a[D3Q19::opposite(q) * stride_ + c]);
    if (layout == AaLayout::kStreamed)
      for_each_fluid_cell(g_, r, [&](int x, int y, int z, std::int64_t c, std::uint32_t mask) {
        for (int q = 0; q < D3Q19::kQ; ++q) put(q, c, a[state_slot(g_, layout, stride_, x, y, z, c, q, mask)]);
      });
  }
}

template <class Real>
template <class Get>
void PopulationStore<Real>::write_canonical(Get&& get) {
  Real* a = storage_.get();
  const std::int64_t cells = g_.cells;
#pragma omp parallel for schedule(static) num_threads(threads_)
  for (std::int64_t c = 0; c < cells; ++c)
    for (int q = 0; q < D3Q19::kQ; ++q) a[D3Q19::opposite(q) * stride_ + c] = static_cast<Real>(get(q, c));
  layout_ = AaLayout::kCollided;
}

}  // namespace fluid
