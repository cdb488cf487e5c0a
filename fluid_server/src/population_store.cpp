#include "population_store.hpp"

#include <cmath>
#include <limits>
#include <new>
#include <vector>

#include "bgk_guo.hpp"

namespace fluid {

namespace {
constexpr std::int64_t kAlignBytes = 64;
}  // namespace

template <class Real>
PopulationStore<Real>::PopulationStore(const Geometry& geometry, const double (&force)[3], int threads)
    : g_(geometry), force_{force[0], force[1], force[2]}, threads_(threads) {
  constexpr std::int64_t per_line = kAlignBytes / static_cast<std::int64_t>(sizeof(Real));
  // Round to a cache line, then add 3 lines so block q starts 192 q bytes (mod 4 KiB) from block 0.
  stride_ = (g_.cells + per_line - 1) / per_line * per_line + 3 * per_line;
  void* p = std::aligned_alloc(kAlignBytes, bytes());
  if (!p) throw std::bad_alloc();
  storage_.reset(static_cast<Real*>(p));
}

// Moments of the stored post-collision populations f*. BGK + Guo conserves mass and adds exactly
// F to the momentum (sum_i (f_i - f_eq_i) c_i = -F/2 relaxed by 1/tau, plus (1 - 1/(2 tau)) F
// from the source), so rho = sum f*, rho u = sum f* c - F/2 equal the pre-collision Guo moments
// rho u = sum f c + F/2 of the streamed populations of the same step, without streaming.
template <class Real>
void PopulationStore<Real>::cell_moments(int x, int y, int z, std::int64_t cell, std::uint32_t mask, double& rho,
                                         double (&u)[3]) const {
  const Real* f = storage_.get();
  Real fin[D3Q19::kQ];
  for (int q = 0; q < D3Q19::kQ; ++q) fin[q] = f[state_slot(g_, layout_, stride_, x, y, z, cell, q, mask)];
  Real r = fin[0];
  for (int q = 1; q < D3Q19::kQ; ++q) r += fin[q];
  Real jx, jy, jz;
  BgkGuoCollision<Real>::moments(fin, jx, jy, jz);
  rho = static_cast<double>(r);
  u[0] = (static_cast<double>(jx) - 0.5 * force_[0]) / rho;
  u[1] = (static_cast<double>(jy) - 0.5 * force_[1]) / rho;
  u[2] = (static_cast<double>(jz) - 0.5 * force_[2]) / rho;
}

template <class Real>
void PopulationStore<Real>::cell_fields(Fields& out, double rho_solid) const {
  const std::int64_t rows = g_.rows();
#pragma omp parallel for schedule(static) num_threads(threads_)
  for (std::int64_t r = 0; r < rows; ++r) {
    for (std::int64_t c = r * g_.nx; c < (r + 1) * g_.nx; ++c) {
      // Solid cells (and, overwritten below, fluid ones).
      out.density[c] = rho_solid;
      for (int a = 0; a < 3; ++a) out.velocity[3 * c + a] = 0;
      out.solid_fraction[c] = g_.solid[c] ? 1.0 : 0.0;
    }
    for_each_fluid_cell(g_, r, [&](int x, int y, int z, std::int64_t c, std::uint32_t mask) {
      double rho, u[3];
      cell_moments(x, y, z, c, mask, rho, u);
      out.density[c] = rho;
      for (int a = 0; a < 3; ++a) out.velocity[3 * c + a] = u[a];
    });
  }
}

// One pass over the lattice for the instability checks. The runs (most cells) sum their 19
// stored populations row-wise, one direction at a time over contiguous x (vectorised), into
// per-row moment buffers; the dirty cells use cell_moments. Sums in double.
template <class Real>
Health PopulationStore<Real>::health() const {
  constexpr int kQ = D3Q19::kQ;
  const std::int64_t rows = g_.rows();
  const int nx = g_.nx, ny = g_.ny;
  const double cs = std::sqrt(D3Q19::kCs2);
  const Real* a = storage_.get();
  const AaLayout layout = layout_;
  double min_rho = std::numeric_limits<double>::infinity(), max_rho = -min_rho, max_u2 = 0;
  double sum_ux = 0, sum_uy = 0, sum_uz = 0;
  std::int64_t first_bad = std::numeric_limits<std::int64_t>::max();
  int all_finite = 1;
#pragma omp parallel num_threads(threads_) \
    reduction(min : min_rho, first_bad) reduction(max : max_rho, max_u2) reduction(&& : all_finite) \
    reduction(+ : sum_ux, sum_uy, sum_uz)
  {
    std::vector<double> m0(static_cast<std::size_t>(nx)), m1(m0), m2(m0), m3(m0);
    auto account = [&](std::int64_t c, double rho, double ux, double uy, double uz) {
      const double u2 = ux * ux + uy * uy + uz * uz;
      const bool finite = std::isfinite(rho) && std::isfinite(u2);
      if (!finite) all_finite = 0;
      if (!finite || !(rho > 0) || !(u2 < cs * cs)) first_bad = std::min(first_bad, c);
      if (finite) {
        min_rho = std::min(min_rho, rho);
        max_rho = std::max(max_rho, rho);
        max_u2 = std::max(max_u2, u2);
        sum_ux += ux;
        sum_uy += uy;
        sum_uz += uz;
      }
    };
#pragma omp for schedule(static)
    for (std::int64_t r = 0; r < rows; ++r) {
      const int y = static_cast<int>(r % ny), z = static_cast<int>(r / ny);
      const std::int64_t row = r * nx;
      double* __restrict rho = m0.data();
      double* __restrict jx = m1.data();
      double* __restrict jy = m2.data();
      double* __restrict jz = m3.data();
      for (std::int64_t k = g_.run_begin[r]; k < g_.run_begin[r + 1]; ++k) {
        const int x0 = g_.runs[k].x0, x1 = g_.runs[k].x1;
        const std::uint32_t mask = g_.runs[k].link_mask;
        // f*_q of cell x: state_slot of the run's first cell, shifted by x - x0 (runs exclude
        // the x faces, so no slot of a run wraps in x).
        const Real* src[kQ];
        for (int q = 0; q < kQ; ++q) src[q] = a + state_slot(g_, layout, stride_, x0, y, z, row + x0, q, mask) - x0;
          // All 19 directions of a cell at once (constant c_q: the products fold into adds), the
          // x loop vectorised; the checks in a second, scalar loop (a vectorised one was no faster).
#pragma GCC ivdep
        for (int x = x0; x < x1; ++x) {
          double m_rho = 0, m_x = 0, m_y = 0, m_z = 0;
#pragma GCC unroll 19
          for (int q = 0; q < kQ; ++q) {
            const double v = static_cast<double>(src[q][x]);
            m_rho += v;
            m_x += D3Q19::kC[q][0] * v;
            m_y += D3Q19::kC[q][1] * v;
            m_z += D3Q19::kC[q][2] * v;
          }
          rho[x] = m_rho;
          jx[x] = m_x;
          jy[x] = m_y;
          jz[x] = m_z;
        }
        for (int x = x0; x < x1; ++x)
          account(row + x, rho[x], (jx[x] - 0.5 * force_[0]) / rho[x], (jy[x] - 0.5 * force_[1]) / rho[x],
                  (jz[x] - 0.5 * force_[2]) / rho[x]);
      }
      for (std::int64_t k = g_.dirty_begin[r]; k < g_.dirty_begin[r + 1]; ++k) {
        const int x = g_.dirty[k].x;
        double rho_c, u[3];
        cell_moments(x, y, z, row + x, g_.dirty[k].link_mask, rho_c, u);
        account(row + x, rho_c, u[0], u[1], u[2]);
      }
    }
  }
  Health h;
  if (g_.fluid_cells > 0 && min_rho <= max_rho) {
    h.min_density = min_rho;
    h.max_density = max_rho;
  }
  h.max_speed = std::sqrt(max_u2);
  if (g_.fluid_cells > 0)
    h.mean_velocity = {sum_ux / double(g_.fluid_cells), sum_uy / double(g_.fluid_cells),
                       sum_uz / double(g_.fluid_cells)};
  h.finite = all_finite != 0;
  h.first_bad_cell = first_bad == std::numeric_limits<std::int64_t>::max() ? -1 : first_bad;
  return h;
}

template <class Real>
double PopulationStore<Real>::total_mass() const {
  const std::int64_t rows = g_.rows();
  const Real* f = storage_.get();
  double mass = 0;
#pragma omp parallel for schedule(static) num_threads(threads_) reduction(+ : mass)
  for (std::int64_t r = 0; r < rows; ++r) {
    for_each_fluid_cell(g_, r, [&](int x, int y, int z, std::int64_t c, std::uint32_t mask) {
      double rho = 0;
      for (int q = 0; q < D3Q19::kQ; ++q)
        rho += static_cast<double>(f[state_slot(g_, layout_, stride_, x, y, z, c, q, mask)]);
      mass += rho;
    });
  }
  return mass;
}

template class PopulationStore<float>;
template class PopulationStore<double>;

}  // namespace fluid
