// Coverage of the lattice by spheres: solid fractions and IMB weights, lattice units (cells).
//
// Input of the immersed moving boundary scheme (paper Wang et al. 2023, section 2.2):
//   - eps_p: solid fraction of a cell due to particle p, by one of the rules of
//     SolidFractionMethod (fluid.hpp); kLinear is the paper's Eq. 14, in the form of
//     reference/physics.md section 5 (Jones & Williams 2017);
//   - B_p: the weight of Eq. 10, B_p = eps_p (tau - 1/2) / ((1 - eps_t) + (tau - 1/2)),
//     eps_t = sum_p eps_p, the multi-particle form of Liu & Wu (2019) / Wang et al. (2020).
//     Overlapping particles can make eps_t > 1: the denominator then uses eps_t = 1 (its value for
//     a fully solid cell, where Eq. 10 gives B = eps_t and 1 - eps_t must not turn negative), and
//     all B_p of the cell are scaled down together so that B = sum_p B_p <= 1.
// The result is a compact list of covered cells (eps_t > 0), each with up to
// kMaxParticlesPerCell (particle, eps, B, r, u_s) entries, and a lattice-sized map from a cell to
// its place in that list. Building it visits only the bounding box of each sphere.
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
#include <vector>

#include "fluid/fluid.hpp"
#include "geometry.hpp"

namespace fluid {

// f_r(R) = V_a(R) - R + 1/2 of the Jones & Williams linear approximation (physics.md section 5),
// R in cells, R > 1/sqrt(2). f_r -> 1/2 - 1/(12 R) for large R.
double jones_williams_offset(double radius);

// kLinear's rule, eps = clamp(f_r(R) - D, 0, 1) with D = |r| - R (`offset` = f_r(R)).
inline double linear_solid_fraction(double distance, double radius, double offset) {
  return std::clamp(offset - (distance - radius), 0.0, 1.0);
}

// Solid fraction of the cell whose centre lies at r = x_cell - x_p from the centre of a sphere of
// radius R. `offset` is jones_williams_offset(R) (used by kLinear only), `points` the sub-cell
// points per axis (kSampling only).
double cell_solid_fraction(SolidFractionMethod method, const std::array<double, 3>& r, double radius, double offset,
                           int points);

// Distance from a sphere's centre beyond which a cell centre gets eps = 0 by `method` (linear:
// R + f_r(R); plain: R + 1/2; sampling: R + sqrt(3)/2), widened by 1e-9 of itself for round-off:
// no cell whose centre lies at or beyond it is covered.
double coverage_reach(SolidFractionMethod method, double radius);

// The rows (y, z) of the lattice that no particle reaches: every cell centre of the row lies at
// least coverage_reach() from every particle's centre (its periodic images included), already in
// the y-z plane. All-solid rows are left out (nothing to sweep). The rows come in runs of
// consecutive rows, the longest runs first. No covered cell lies in a free row.
struct FreeRows {
  std::vector<std::int32_t> rows;
  std::vector<std::uint8_t> reached;              // build()'s per-row scratch, kept between builds
  std::vector<std::array<std::int32_t, 2>> runs;  // and its runs [first, end)

  // `fixed_rows`: per row, 1 where a static wall cell lies (such a row is never free); may be empty.
  void build(const Geometry& g, const std::vector<ParticleState>& particles, SolidFractionMethod method,
             const std::vector<std::uint8_t>& fixed_rows);
  void clear() { rows.clear(); }
  std::size_t bytes() const {
    return rows.capacity() * sizeof(std::int32_t) + reached.capacity() + runs.capacity() * sizeof(runs[0]);
  }
};

// One particle's share of a covered cell (or a static wall's: particle -1, at rest).
struct CoverEntry {
  std::int32_t particle = -1;              // index into the particle list of set_particles(); -1: wall
  double eps = 0;                          // eps_p
  double weight = 0;                       // B_p (Eq. 10, rescaled so that B <= 1)
  std::array<double, 3> offset{};          // r = x_cell - x_p for the image that covers the cell
  std::array<double, 3> solid_velocity{};  // u_s = v + omega x r
};

// A cell one particle reaches (build_coverage's work list, before the merge into the cells).
struct CoverCandidate {
  std::int64_t cell;
  double eps;
  std::int32_t index[3];     // unwrapped cell indices (the image of the particle that reaches it)
  std::int32_t target = -1;  // the merge: index of the covered cell,
  std::int32_t rank = -1;    // and of this entry in it (its particle order among the cell's)
};

struct CoveredCell {
  std::int64_t cell = 0;
  std::int32_t x = 0, y = 0, z = 0;
  std::uint32_t link_mask = 0;  // as Geometry's: bit q set = direction q bounces back
  std::int32_t count = 0;       // entries in use (those beyond are unspecified)
  double eps_total = 0;         // eps_t = sum_p eps_p (before any drop), not clamped
  double weight = 0;            // B = sum_p B_p <= 1
  std::array<CoverEntry, kMaxParticlesPerCell> entry{};
};

// Where a covered cell is (its slots, the sweep's block): the part of CoveredCell that the
// passes over all covered cells need, 24 B instead of the record's 336.
struct CoveredKey {
  std::int64_t cell;
  std::int32_t x, y, z;
  std::uint32_t link_mask;
};

struct Coverage {
  std::vector<CoveredCell> cells;  // in the order the particles first reach them
  std::vector<CoveredKey> keys;    // per covered cell, as cells[k]'s
  // Per lattice cell: index into `cells`, or -1. Empty until particles are first set.
  std::vector<std::int32_t> slot;
  std::int64_t dropped_entries = 0;  // entries lost to the kMaxParticlesPerCell limit
  // build_coverage's per-particle work lists, kept between builds (no allocation per step);
  // after a build without dropped entries, scratch[p] lists particle p's cells (target, rank:
  // its entry), which is how the loads are summed per particle.
  std::vector<std::vector<CoverCandidate>> scratch;
  std::vector<std::int32_t> entry_count;   // the merge's entries per covered cell
  std::vector<std::int32_t> shared_cells;  // the merge's cells of more than one particle

  bool covered(std::int64_t cell) const { return !slot.empty() && slot[static_cast<std::size_t>(cell)] >= 0; }
  std::size_t bytes() const {
    std::size_t b = cells.capacity() * sizeof(CoveredCell) + keys.capacity() * sizeof(CoveredKey) +
                    slot.capacity() * sizeof(std::int32_t);
    for (const auto& list : scratch) b += list.capacity() * sizeof(CoverCandidate);
    b += (entry_count.capacity() + shared_cells.capacity()) * sizeof(std::int32_t);
    return b;
  }
};

// Throws std::invalid_argument naming the particle id for a state the coverage cannot use
// (non-finite values, radius <= 0 or <= 1/sqrt(2) for kLinear, 2 R >= n on a periodic axis).
void validate_particles(const Geometry& g, const std::vector<ParticleState>& particles, SolidFractionMethod method);

// Rebuilds `coverage` for these particles (clearing the previous one in O(previously covered)).
// Wall-solid cells are never covered. Cost ~ (2 R + 3)^3 cells per particle: the particles'
// cells are found on `threads` threads, then merged in particle order on one, so the result does
// not depend on the thread count.
// `fixed`: the static wall cells (FluidSetup::wall_cells) as candidates of one more list after the
// particles' (their entries come last in a cell, with particle -1 and u_s = 0).
void build_coverage(const Geometry& g, const std::vector<ParticleState>& particles, SolidFractionMethod method,
                    int sampling_points, double tau, Coverage& coverage, int threads = 1,
                    const std::vector<CoverCandidate>& fixed = {});

}  // namespace fluid
