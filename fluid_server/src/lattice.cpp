#include "lattice.hpp"

#include <omp.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdlib>
#include <exception>
#include <limits>
#include <new>
#include <stdexcept>
#include <string>
#include <thread>
#include <utility>

namespace fluid {

static_assert(D3Q19::kQ == kPopulationsPerCell);

namespace {

constexpr std::int64_t kAlignBytes = 64;

const double (&as_array(const std::array<double, 3>& a))[3] { return *reinterpret_cast<const double(*)[3]>(a.data()); }

}  // namespace

template <class Real>
void LatticeSolver<Real>::FreeDeleter::operator()(Real* p) const {
  std::free(p);
}

template <class Real>
LatticeSolver<Real>::LatticeSolver(const FluidSetup& setup)
    : setup_(setup),
      geometry_(build_geometry(setup)),
      collision_(setup.tau, as_array(setup.body_force)),
      force_{setup.body_force[0], setup.body_force[1], setup.body_force[2]},
      threads_(setup.threads > 0 ? setup.threads : omp_get_max_threads()),
      segments_(build_fluid_segments(geometry_)),
      imb_(setup.tau, as_array(setup.body_force)) {
  // A step on a small lattice is shorter than the cost of waking and joining threads (and a
  // shared, busy machine makes the barrier far worse): run small lattices on one thread. The
  // results do not depend on the thread count either way.
  constexpr std::int64_t kMinCellsForThreads = 16384;
  if (geometry_.fluid_cells < kMinCellsForThreads) threads_ = 1;
  constexpr std::int64_t per_line = kAlignBytes / static_cast<std::int64_t>(sizeof(Real));
  // Round to a cache line, then add 3 lines so block q starts 192 q bytes (mod 4 KiB) from block 0.
  stride_ = (geometry_.cells + per_line - 1) / per_line * per_line + 3 * per_line;
  const std::size_t bytes = static_cast<std::size_t>(D3Q19::kQ * stride_) * sizeof(Real);
  void* p = std::aligned_alloc(kAlignBytes, bytes);
  if (!p) throw std::bad_alloc();
  storage_.reset(static_cast<Real*>(p));
  // Uniform initial state, as set_equilibrium() of uniform fields would set it (without building
  // the fields: they would be 32 B per cell at the peak); the parallel write places the pages
  // next to the threads that stream them.
  double feq_fluid[D3Q19::kQ], feq_solid[D3Q19::kQ];
  {
    const double rho = setup.initial_density, zero[3] = {0, 0, 0};
    double u[3];
    for (int a = 0; a < 3; ++a) u[a] = setup.initial_velocity[a] + 0.5 * force_[a] / rho;
    for (int q = 0; q < D3Q19::kQ; ++q) {
      feq_fluid[q] = equilibrium_textbook<double>(q, rho, u);
      feq_solid[q] = equilibrium_textbook<double>(q, rho, zero);
    }
  }
  write_canonical([&](int q, std::int64_t c) { return geometry_.solid[c] ? feq_solid[q] : feq_fluid[q]; });
}

// A step is the in-place fast kernel over every fluid cell; with particles the covered cells are
// collided before it (from their input slots, which the sweep then overwrites) and their results
// written over their slots inside it, after each block of rows (imb.hpp). Without particles: the plain step only.
//
// With two threads, the coverage of new particle positions (a chain of small memory-bound
// passes, most of them serial, which a second thread speeds up by a few per cent at most on this
// machine: bench/RESULTS.md) is built on one thread while the other sweeps rows that no
// particle reaches (free_rows_, from set_particles); then both collide the covered cells, and
// the sweep does the remaining rows. The early rows touch none of the covered cells' slots: a
// cell's slots are its own for the step (stream_collide.hpp), and no cell of a free row is
// covered. Which rows go early changes no result.
template <class Real>
void LatticeSolver<Real>::coverage_of_particles(Coverage& coverage, int threads) const {
  build_coverage(geometry_, particles_, setup_.solid_fraction_method, setup_.sampling_points, setup_.tau, coverage,
                 threads);
}

template <class Real>
void LatticeSolver<Real>::refresh_coverage(int threads) {
  if (!coverage_stale_) return;
  const double start = omp_get_wtime();
  try {
    if (fail_next_coverage_) {
      fail_next_coverage_ = false;
      throw std::bad_alloc();  // fail_next_coverage_build(), for the tests
    }
    coverage_of_particles(coverage_, threads);
  } catch (...) {
    // A build that fails half way may leave the slot map and the keys out of step (the next
    // build clears the slots from the keys): start the next one from nothing.
    coverage_ = Coverage{};
    throw;
  }
  // Both written in full by each step's collision before they are read: no clearing per step.
  covered_by_block_.build(geometry_, coverage_);
  exchange_.resize(coverage_.cells.size());
  imb_out_.resize(coverage_.cells.size() * D3Q19::kQ);
  coverage_stale_ = false;
  phases_.coverage_seconds += omp_get_wtime() - start;
  ++phases_.coverage_builds;
}

template <class Real>
void LatticeSolver<Real>::collide_covered(int threads) {
  refresh_coverage(threads);
  if (coverage_.cells.empty()) return;
  const double start = omp_get_wtime();
  imb_collide_covered<Real>(geometry_, coverage_, covered_by_block_, layout_, storage_.get(), stride_, imb_, exchange_,
                            imb_out_, threads, &collision_split_);
  const double collided = omp_get_wtime();
  add_exchange_loads(coverage_, particles_, exchange_, load_sum_, threads);  // the loads are known before the sweep
  phases_.collision_seconds += collided - start;
  phases_.loads_seconds += omp_get_wtime() - collided;
  ++phases_.collisions;
}

template <class Real>
void LatticeSolver<Real>::first_half() {
  rows_swept_early_ = 0;
  if (!free_rows_.rows.empty() && coverage_stale_) {
    if (row_done_.empty()) row_done_.assign(static_cast<std::size_t>(geometry_.rows()), 0);
    std::atomic<bool> coverage_built{false}, rows_exhausted{false};
    std::atomic<std::int64_t> swept{0};
    std::exception_ptr failure;
    std::string failure_what;
    Real* a = storage_.get();
#pragma omp parallel num_threads(2)
    {
      if (omp_get_thread_num() == 0) {
        try {
          refresh_coverage(1);
        } catch (const std::exception& e) {
          failure = std::current_exception();
          failure_what = e.what();
        } catch (...) {
          failure = std::current_exception();
          failure_what = "unknown error";
        }
        // The tests' hold (hold_coverage_for_early_rows): wait for the other thread's rows.
        if (omp_get_num_threads() == 2)
          while (swept.load(std::memory_order_acquire) < early_rows_hold_ &&
                 !rows_exhausted.load(std::memory_order_acquire))
            std::this_thread::yield();
        coverage_built.store(true, std::memory_order_release);
      } else {
        for (const std::int32_t r : free_rows_.rows) {
          if (coverage_built.load(std::memory_order_acquire)) break;
          aa_row<Real>(geometry_, segments_, layout_, r, a, stride_, collision_);
          row_done_[static_cast<std::size_t>(r)] = 1;
          swept.fetch_add(1, std::memory_order_release);
        }
        rows_exhausted.store(true, std::memory_order_release);
      }
    }
    rows_swept_early_ = swept.load();
    if (failure) {
      // Out of memory in the coverage, with rows already swept: the step cannot be finished or
      // undone. Later steps and readers refuse until the populations are set again.
      forget_early_rows();
      broken_ = failure_what;
      std::rethrow_exception(failure);
    }
    phases_.early_rows += rows_swept_early_;
  }
  collide_covered(threads_);
}

template <class Real>
void LatticeSolver<Real>::forget_early_rows() {
  for (const std::int32_t r : free_rows_.rows) row_done_[static_cast<std::size_t>(r)] = 0;
  rows_swept_early_ = 0;
}

template <class Real>
void LatticeSolver<Real>::sweep_and_scatter() {
  Real* a = storage_.get();
  const std::uint8_t* done = rows_swept_early_ > 0 ? row_done_.data() : nullptr;
  if (coverage_.cells.empty()) {
    stream_collide_aa<Real>(geometry_, segments_, layout_, a, stride_, collision_, threads_, NoBlockWork{}, done);
  } else {
    const ImbScatterBlock<Real> scatter{CoveredSlots(geometry_, layout_, stride_), &covered_by_block_, imb_out_.data(),
                                        a};
    stream_collide_aa<Real>(geometry_, segments_, layout_, a, stride_, collision_, threads_, scatter, done);
  }
  if (done) forget_early_rows();
  layout_ = layout_ == AaLayout::kCollided ? AaLayout::kStreamed : AaLayout::kCollided;
  ++steps_;
}

template <class Real>
void LatticeSolver<Real>::require_no_pending(const char* what, bool sets_whole_state) const {
  if (pending_)
    throw std::logic_error(std::string("LatticeSolver::") + what + " between begin_step() and end_step() of step " +
                           std::to_string(steps_ + 1));
  if (!broken_.empty() && !sets_whole_state)
    throw std::logic_error(std::string("LatticeSolver::") + what + " after step " + std::to_string(steps_ + 1) +
                           " failed half done (" + broken_ + "): set_populations, set_equilibrium or restore first");
}

template <class Real>
void LatticeSolver<Real>::advance(std::int64_t steps) {
  require_no_pending("advance");
  for (std::int64_t n = 0; n < steps; ++n) {
    first_half();
    sweep_and_scatter();
  }
  finish_loads(steps);
}

template <class Real>
void LatticeSolver<Real>::begin_step() {
  require_no_pending("begin_step");
  first_half();
  finish_loads(1);
  pending_ = true;
}

template <class Real>
void LatticeSolver<Real>::end_step() {
  if (!pending_) throw std::logic_error("LatticeSolver::end_step without begin_step");
  sweep_and_scatter();
  pending_ = false;
}

// The oracle runs the two-array pull kernel on a canonical copy (scratch arrays that live only
// while it runs), then stores the result back in layout kCollided.
template <class Real>
void LatticeSolver<Real>::advance_reference(std::int64_t steps) {
  require_no_pending("advance_reference");
  refresh_coverage(threads_);
  const bool imb = !coverage_.cells.empty();
  const std::size_t n = static_cast<std::size_t>(D3Q19::kQ * stride_);
  std::vector<Real> scratch(2 * n);
  Real* current = scratch.data();
  Real* next = current + n;
  read_canonical([&](int q, std::int64_t c, Real f) {
    current[q * stride_ + c] = f;
    next[q * stride_ + c] = f;  // solid cells keep a defined value in both arrays
  });
  for (std::int64_t k = 0; k < steps; ++k) {
    stream_collide_reference<Real>(geometry_, current, next, stride_, setup_.tau, force_, imb ? &coverage_ : nullptr,
                                   &exchange_);
    if (imb) add_exchange_loads(coverage_, particles_, exchange_, load_sum_, threads_);
    std::swap(current, next);
    ++steps_;
  }
  write_canonical([&](int q, std::int64_t c) { return current[q * stride_ + c]; });
  finish_loads(steps);
}

template <class Real>
void LatticeSolver<Real>::set_particles(const std::vector<ParticleState>& particles) {
  require_no_pending("set_particles");
  validate_particles(geometry_, particles, setup_.solid_fraction_method);  // throws before any change
  particles_ = particles;
  // The coverage is built by the next step (first_half), or by a reader that needs it.
  coverage_stale_ = true;
  load_sum_.assign(particles_.size(), HydroLoad{});
  loads_.assign(particles_.size(), HydroLoad{});
  // With two threads the next step sweeps the rows no particle reaches while it builds the
  // coverage (first_half). Worth it when they can keep the second thread busy meanwhile (7-8 % of
  // the sweep for the duct of case 9 on this machine).
  free_rows_.clear();
  if (threads_ != 2 || particles_.empty() || geometry_.rows() > std::numeric_limits<std::int32_t>::max()) return;
  free_rows_.build(geometry_, particles_, setup_.solid_fraction_method);
  if (static_cast<std::int64_t>(free_rows_.rows.size()) * 16 < geometry_.rows()) free_rows_.clear();
}

template <class Real>
void LatticeSolver<Real>::finish_loads(std::int64_t steps) {
  if (particles_.empty() || steps <= 0) return;
  constexpr double kPi = 3.14159265358979323846;
  for (std::size_t p = 0; p < particles_.size(); ++p) {
    const double r = particles_[p].radius, volume = 4.0 / 3.0 * kPi * r * r * r;
    HydroLoad& sum = load_sum_[p];
    HydroLoad& load = loads_[p];
    for (int a = 0; a < 3; ++a) {
      load.force[a] = sum.force[a] / static_cast<double>(steps) + volume * force_[a];  // + V_p F (fluid.hpp)
      load.torque[a] = sum.torque[a] / static_cast<double>(steps);
    }
    sum = HydroLoad{};
  }
}

namespace {

// Calls f(x, y, z, cell, link_mask) for every fluid cell of row r (runs, then the dirty cells).
template <class F>
inline void for_each_fluid_cell(const Geometry& g, std::int64_t r, F&& f) {
  const int y = static_cast<int>(r % g.ny), z = static_cast<int>(r / g.ny);
  const std::int64_t row = r * g.nx;
  for (std::int64_t k = g.run_begin[r]; k < g.run_begin[r + 1]; ++k)
    for (int x = g.runs[k].x0; x < g.runs[k].x1; ++x) f(x, y, z, row + x, g.runs[k].link_mask);
  for (std::int64_t k = g.dirty_begin[r]; k < g.dirty_begin[r + 1]; ++k)
    f(g.dirty[k].x, y, z, row + g.dirty[k].x, g.dirty[k].link_mask);
}

}  // namespace

template <class Real>
template <class Put>
void LatticeSolver<Real>::read_canonical(Put&& put) const {
  const Real* a = storage_.get();
  const std::int64_t rows = geometry_.rows(), nx = geometry_.nx;
  const AaLayout layout = layout_;
#pragma omp parallel for schedule(static) num_threads(threads_)
  for (std::int64_t r = 0; r < rows; ++r) {
    for (std::int64_t c = r * nx; c < (r + 1) * nx; ++c)
      if (layout == AaLayout::kCollided || geometry_.solid[c])
        for (int q = 0; q < D3Q19::kQ; ++q) put(q, c, a[D3Q19::opposite(q) * stride_ + c]);
    if (layout == AaLayout::kStreamed)
      for_each_fluid_cell(geometry_, r, [&](int x, int y, int z, std::int64_t c, std::uint32_t mask) {
        for (int q = 0; q < D3Q19::kQ; ++q) put(q, c, a[state_slot(geometry_, layout, stride_, x, y, z, c, q, mask)]);
      });
  }
}

template <class Real>
template <class Get>
void LatticeSolver<Real>::write_canonical(Get&& get) {
  Real* a = storage_.get();
  const std::int64_t cells = geometry_.cells;
#pragma omp parallel for schedule(static) num_threads(threads_)
  for (std::int64_t c = 0; c < cells; ++c)
    for (int q = 0; q < D3Q19::kQ; ++q) a[D3Q19::opposite(q) * stride_ + c] = static_cast<Real>(get(q, c));
  layout_ = AaLayout::kCollided;
}

// Moments of the stored post-collision populations f*. BGK + Guo conserves mass and adds exactly
// F to the momentum (sum_i (f_i - f_eq_i) c_i = -F/2 relaxed by 1/tau, plus (1 - 1/(2 tau)) F
// from the source), so rho = sum f*, rho u = sum f* c - F/2 equal the pre-collision Guo moments
// rho u = sum f c + F/2 of the streamed populations of the same step, without streaming.
template <class Real>
void LatticeSolver<Real>::cell_moments(int x, int y, int z, std::int64_t cell, std::uint32_t mask, double& rho,
                                       double (&u)[3]) const {
  const Real* f = storage_.get();
  Real fin[D3Q19::kQ];
  for (int q = 0; q < D3Q19::kQ; ++q) fin[q] = f[state_slot(geometry_, layout_, stride_, x, y, z, cell, q, mask)];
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
Fields LatticeSolver<Real>::fields() const {
  require_no_pending("fields");  // rows swept early hold the coming step already
  Fields out;
  const std::int64_t cells = geometry_.cells, rows = geometry_.rows();
  out.density.resize(static_cast<std::size_t>(cells));
  out.velocity.resize(static_cast<std::size_t>(3 * cells));
  out.solid_fraction.resize(static_cast<std::size_t>(cells));
#pragma omp parallel for schedule(static) num_threads(threads_)
  for (std::int64_t r = 0; r < rows; ++r) {
    for (std::int64_t c = r * geometry_.nx; c < (r + 1) * geometry_.nx; ++c) {
      // Solid cells (and, overwritten below, fluid ones).
      out.density[c] = setup_.initial_density;
      for (int a = 0; a < 3; ++a) out.velocity[3 * c + a] = 0;
      out.solid_fraction[c] = geometry_.solid[c] ? 1.0 : 0.0;
    }
    for_each_fluid_cell(geometry_, r, [&](int x, int y, int z, std::int64_t c, std::uint32_t mask) {
      double rho, u[3];
      cell_moments(x, y, z, c, mask, rho, u);
      out.density[c] = rho;
      for (int a = 0; a < 3; ++a) out.velocity[3 * c + a] = u[a];
    });
  }
  Coverage scratch;  // set_particles leaves the coverage to the next step: build it here if not built yet
  if (coverage_stale_) coverage_of_particles(scratch, threads_);
  for (const CoveredCell& c : (coverage_stale_ ? scratch : coverage_).cells)
    out.solid_fraction[c.cell] = std::min(c.eps_total, 1.0);
  return out;
}

// One pass over the lattice for the instability checks. The runs (most cells) sum their 19
// stored populations row-wise, one direction at a time over contiguous x (vectorised), into
// per-row moment buffers; the dirty cells use cell_moments. Sums in double.
template <class Real>
Health LatticeSolver<Real>::health() const {
  require_no_pending("health");
  constexpr int kQ = D3Q19::kQ;
  const std::int64_t rows = geometry_.rows();
  const int nx = geometry_.nx, ny = geometry_.ny;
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
      for (std::int64_t k = geometry_.run_begin[r]; k < geometry_.run_begin[r + 1]; ++k) {
        const int x0 = geometry_.runs[k].x0, x1 = geometry_.runs[k].x1;
        const std::uint32_t mask = geometry_.runs[k].link_mask;
        // f*_q of cell x: state_slot of the run's first cell, shifted by x - x0 (runs exclude
        // the x faces, so no slot of a run wraps in x).
        const Real* src[kQ];
        for (int q = 0; q < kQ; ++q)
          src[q] = a + state_slot(geometry_, layout, stride_, x0, y, z, row + x0, q, mask) - x0;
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
      for (std::int64_t k = geometry_.dirty_begin[r]; k < geometry_.dirty_begin[r + 1]; ++k) {
        const int x = geometry_.dirty[k].x;
        double rho_c, u[3];
        cell_moments(x, y, z, row + x, geometry_.dirty[k].link_mask, rho_c, u);
        account(row + x, rho_c, u[0], u[1], u[2]);
      }
    }
  }
  Health h;
  if (geometry_.fluid_cells > 0 && min_rho <= max_rho) {
    h.min_density = min_rho;
    h.max_density = max_rho;
  }
  h.max_speed = std::sqrt(max_u2);
  if (geometry_.fluid_cells > 0)
    h.mean_velocity = {sum_ux / double(geometry_.fluid_cells), sum_uy / double(geometry_.fluid_cells),
                       sum_uz / double(geometry_.fluid_cells)};
  h.finite = all_finite != 0;
  h.first_bad_cell = first_bad == std::numeric_limits<std::int64_t>::max() ? -1 : first_bad;
  return h;
}

template <class Real>
double LatticeSolver<Real>::total_mass() const {
  require_no_pending("total_mass");
  const std::int64_t rows = geometry_.rows();
  const Real* f = storage_.get();
  double mass = 0;
#pragma omp parallel for schedule(static) num_threads(threads_) reduction(+ : mass)
  for (std::int64_t r = 0; r < rows; ++r) {
    for_each_fluid_cell(geometry_, r, [&](int x, int y, int z, std::int64_t c, std::uint32_t mask) {
      double rho = 0;
      for (int q = 0; q < D3Q19::kQ; ++q)
        rho += static_cast<double>(f[state_slot(geometry_, layout_, stride_, x, y, z, c, q, mask)]);
      mass += rho;
    });
  }
  return mass;
}

template <class Real>
Precision LatticeSolver<Real>::precision() const {
  return sizeof(Real) == sizeof(float) ? Precision::kFloat : Precision::kDouble;
}

template <class Real>
std::size_t LatticeSolver<Real>::bytes_allocated() const {
  return static_cast<std::size_t>(D3Q19::kQ * stride_) * sizeof(Real) + geometry_.table_bytes() + segments_.bytes() +
         setup_.solid.capacity() * sizeof(std::uint8_t) + coverage_.bytes() + exchange_.capacity() * sizeof(Exchange) +
         imb_out_.capacity() * sizeof(Real) + covered_by_block_.bytes() + free_rows_.bytes() + row_done_.capacity();
}

template <class Real>
void LatticeSolver<Real>::set_equilibrium(const Fields& fields) {
  require_no_pending("set_equilibrium", true);
  const std::int64_t cells = geometry_.cells;
  if (static_cast<std::int64_t>(fields.density.size()) != cells)
    throw std::invalid_argument("Fields.density must hold nx*ny*nz = " + std::to_string(cells) + " values, got " +
                                std::to_string(fields.density.size()));
  if (static_cast<std::int64_t>(fields.velocity.size()) != 3 * cells)
    throw std::invalid_argument("Fields.velocity must hold 3*nx*ny*nz = " + std::to_string(3 * cells) +
                                " values, got " + std::to_string(fields.velocity.size()));
  for (std::int64_t c = 0; c < cells; ++c)
    if (!geometry_.solid[c] && !(fields.density[c] > 0))
      throw std::invalid_argument("Fields.density must be > 0 in fluid cells (cell " + std::to_string(c) + ")");
  const double rho0 = setup_.initial_density;
  write_canonical([&](int q, std::int64_t c) {
    double rho = rho0, u[3] = {0, 0, 0};
    if (!geometry_.solid[c]) {
      rho = fields.density[c];
      for (int a = 0; a < 3; ++a) u[a] = fields.velocity[3 * c + a] + 0.5 * force_[a] / rho;
    }
    return equilibrium_textbook<double>(q, rho, u);
  });
  broken_.clear();
}

template <class Real>
std::vector<double> LatticeSolver<Real>::populations() const {
  require_no_pending("populations");
  const std::int64_t cells = geometry_.cells;
  std::vector<double> f(static_cast<std::size_t>(D3Q19::kQ * cells));
  read_canonical([&](int q, std::int64_t c, Real v) { f[q * cells + c] = static_cast<double>(v); });
  return f;
}

template <class Real>
void LatticeSolver<Real>::set_populations(const std::vector<double>& f) {
  require_no_pending("set_populations", true);
  const std::int64_t cells = geometry_.cells;
  if (static_cast<std::int64_t>(f.size()) != D3Q19::kQ * cells)
    throw std::invalid_argument("populations must hold 19*nx*ny*nz = " + std::to_string(D3Q19::kQ * cells) +
                                " values, got " + std::to_string(f.size()));
  write_canonical([&](int q, std::int64_t c) { return f[q * cells + c]; });
  broken_.clear();
}

template <class Real>
void LatticeSolver<Real>::restore(std::int64_t step, const std::vector<double>& f) {
  require_no_pending("restore", true);
  if (step < 0) throw std::invalid_argument("restore: step must be >= 0, got " + std::to_string(step));
  if (static_cast<std::int64_t>(f.size()) != D3Q19::kQ * geometry_.cells)
    throw std::invalid_argument(
        "restore: populations must hold 19*nx*ny*nz = " + std::to_string(D3Q19::kQ * geometry_.cells) +
        " values, got " + std::to_string(f.size()));
  steps_ = step;  // first: where the populations are stored may depend on the step's parity
  set_populations(f);
}

template class LatticeSolver<float>;
template class LatticeSolver<double>;

std::optional<SetupProblem> check_setup(const FluidSetup& s, Precision precision) {
  if (auto problem = check_lattice_shape(s)) return problem;
  auto problem = [](SetupField field, const char* member, std::string what) {
    return std::optional<SetupProblem>(SetupProblem{field, member, std::move(what)});
  };
  if (!(s.tau > 0.5) || !std::isfinite(s.tau))
    return problem(SetupField::kTau, "tau", "must be finite and > 1/2, got " + std::to_string(s.tau));
  for (double f : s.body_force)
    if (!std::isfinite(f)) return problem(SetupField::kBodyForce, "body_force", "must be finite");
  if (!(s.initial_density > 0) || !std::isfinite(s.initial_density))
    return problem(SetupField::kInitialDensity, "initial_density",
                   "must be finite and > 0, got " + std::to_string(s.initial_density));
  for (double u : s.initial_velocity)
    if (!std::isfinite(u)) return problem(SetupField::kInitialVelocity, "initial_velocity", "must be finite");
  if (s.threads < 0) return problem(SetupField::kThreads, "threads", "must be >= 0, got " + std::to_string(s.threads));
  const int max_threads = 4 * std::max(1, omp_get_num_procs());
  if (s.threads > max_threads)
    return problem(
        SetupField::kThreads, "threads",
        "must be at most 4 per processor (" + std::to_string(max_threads) + " here), got " + std::to_string(s.threads));
  const SolidFractionMethod m = s.solid_fraction_method;
  if (m != SolidFractionMethod::kLinear && m != SolidFractionMethod::kSampling && m != SolidFractionMethod::kPlain)
    return problem(SetupField::kSolidFractionMethod, "solid_fraction_method", "is not a SolidFractionMethod");
  if (s.sampling_points < 1 || s.sampling_points > 64)
    return problem(SetupField::kSamplingPoints, "sampling_points",
                   "must be between 1 and 64, got " + std::to_string(s.sampling_points));
  // A lattice this machine cannot hold, refused before any of it is allocated.
  const double cells = double(s.nx) * s.ny * s.nz;
  const double need = cells * lattice_bytes_per_cell(precision);
  const double have = double(sysconf(_SC_PHYS_PAGES)) * double(sysconf(_SC_PAGE_SIZE));
  if (have > 0 && need > have)
    return problem(SetupField::kMemory, "",
                   "a " + std::to_string(s.nx) + "x" + std::to_string(s.ny) + "x" + std::to_string(s.nz) +
                       " lattice needs " + std::to_string(need / 1073741824.0) + " GiB, more than this machine's " +
                       std::to_string(have / 1073741824.0) + " GiB");
  return std::nullopt;
}

std::unique_ptr<FluidSolver> make_fluid_solver(const FluidSetup& setup, Precision precision) {
  if (const auto problem = check_setup(setup, precision)) throw std::invalid_argument(problem->message());
  if (precision == Precision::kFloat) return std::make_unique<LatticeSolver<float>>(setup);
  return std::make_unique<LatticeSolver<double>>(setup);
}

}  // namespace fluid
