#include "coverage.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace fluid {

double jones_williams_offset(double radius) {
  // physics.md section 5, plain atan; V_a is the volume between the lower cell face and the
  // sphere centre plus the intersection volume, per unit cell area (Jones & Williams 2017).
  const double R = radius, R2 = R * R;
  const double s = std::sqrt(R2 - 0.5);
  const double va = (1.0 / 12.0 - R2) * std::atan(0.5 * s / (0.5 - R2)) + s / 3.0 +
                    (R2 - 1.0 / 12.0) * std::atan(0.5 / s) - 4.0 / 3.0 * R2 * R * std::atan(1.0 / (4.0 * R * s));
  return va - R + 0.5;
}

double cell_solid_fraction(SolidFractionMethod method, const std::array<double, 3>& r, double radius, double offset,
                           int points) {
  const double dist = std::sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
  const double d = dist - radius;  // signed distance of the cell centre from the surface
  switch (method) {
    case SolidFractionMethod::kLinear:
      return linear_solid_fraction(dist, radius, offset);
    case SolidFractionMethod::kPlain:
      return std::clamp(0.5 - d, 0.0, 1.0);
    case SolidFractionMethod::kSampling: {
      // A cell lies within sqrt(3)/2 of its centre: wholly inside or outside beyond that.
      constexpr double kHalfDiagonal = 0.8660254037844386;
      if (d <= -kHalfDiagonal) return 1.0;
      if (d >= kHalfDiagonal) return 0.0;
      const double h = 1.0 / points, r2 = radius * radius;
      int inside = 0;
      for (int k = 0; k < points; ++k) {
        const double pz = r[2] + (k + 0.5) * h - 0.5;
        for (int j = 0; j < points; ++j) {
          const double py = r[1] + (j + 0.5) * h - 0.5;
          const double pyz = py * py + pz * pz;
          for (int i = 0; i < points; ++i) {
            const double px = r[0] + (i + 0.5) * h - 0.5;
            inside += px * px + pyz <= r2 ? 1 : 0;
          }
        }
      }
      return static_cast<double>(inside) / (static_cast<double>(points) * points * points);
    }
  }
  return 0.0;
}

double coverage_reach(SolidFractionMethod method, double radius) {
  double reach = radius + 0.8660254037844386;  // kSampling: a cell lies within sqrt(3)/2 of its centre
  if (method == SolidFractionMethod::kLinear)
    reach = radius + jones_williams_offset(radius);  // eps = f_r(R) - (d - R) > 0  <=>  d < R + f_r(R)
  else if (method == SolidFractionMethod::kPlain)
    reach = radius + 0.5;       // eps = 1/2 - (d - R) > 0
  return reach * (1.0 + 1e-9);  // round-off of d and of the caller's distances
}

void FreeRows::build(const Geometry& g, const std::vector<ParticleState>& particles, SolidFractionMethod method,
                     const std::vector<std::uint8_t>& fixed_rows) {
  const int ny = g.ny, nz = g.nz;
  const std::int64_t n_rows = g.rows();
  if (fixed_rows.empty())
    reached.assign(static_cast<std::size_t>(n_rows), 0);
  else
    reached = fixed_rows;
  for (const ParticleState& p : particles) {
    const double reach = coverage_reach(method, p.radius);
    int j0 = static_cast<int>(std::floor(p.position[1] - 0.5 - reach));
    int j1 = static_cast<int>(std::ceil(p.position[1] - 0.5 + reach));
    int k0 = static_cast<int>(std::floor(p.position[2] - 0.5 - reach));
    int k1 = static_cast<int>(std::ceil(p.position[2] - 0.5 + reach));
    if (!g.periodic[1]) {
      j0 = std::max(j0, 0);
      j1 = std::min(j1, ny - 1);
    }
    if (!g.periodic[2]) {
      k0 = std::max(k0, 0);
      k1 = std::min(k1, nz - 1);
    }
    for (int k = k0; k <= k1; ++k) {
      const double dz = k + 0.5 - p.position[2];
      for (int j = j0; j <= j1; ++j) {
        const double dy = j + 0.5 - p.position[1];
        if (dy * dy + dz * dz < reach * reach)
          reached[static_cast<std::size_t>(wrap_index(j, ny) + static_cast<std::int64_t>(ny) * wrap_index(k, nz))] = 1;
      }
    }
  }
  for (std::int64_t r = 0; r < n_rows; ++r)  // all solid: no run and no dirty cell
    if (g.run_begin[r] == g.run_begin[r + 1] && g.dirty_begin[r] == g.dirty_begin[r + 1])
      reached[static_cast<std::size_t>(r)] = 1;
  // Longest runs first: the caller takes rows from the front, so they come in few long stretches
  // and the rows it leaves are cut in few places (the duct of case 9 has some 250 runs of free
  // rows, most of them short).
  runs.clear();
  for (std::int64_t r = 0; r < n_rows;) {
    if (reached[static_cast<std::size_t>(r)]) {
      ++r;
      continue;
    }
    std::int64_t e = r;
    while (e < n_rows && !reached[static_cast<std::size_t>(e)]) ++e;
    runs.push_back({static_cast<std::int32_t>(r), static_cast<std::int32_t>(e)});
    r = e;
  }
  std::stable_sort(runs.begin(), runs.end(), [](const auto& a, const auto& b) { return a[1] - a[0] > b[1] - b[0]; });
  rows.clear();
  for (const auto& run : runs)
    for (std::int32_t r = run[0]; r < run[1]; ++r) rows.push_back(r);
}

void validate_particles(const Geometry& g, const std::vector<ParticleState>& particles, SolidFractionMethod method) {
  const int n[3] = {g.nx, g.ny, g.nz};
  for (const ParticleState& p : particles) {
    const std::string who = "ParticleState (id " + std::to_string(p.id) + ")";
    bool finite = std::isfinite(p.radius);
    for (int a = 0; a < 3; ++a)
      finite = finite && std::isfinite(p.position[a]) && std::isfinite(p.velocity[a]) &&
               std::isfinite(p.angular_velocity[a]);
    if (!finite) throw std::invalid_argument(who + ": radius, position, velocity and angular_velocity must be finite");
    if (!(p.radius > 0)) throw std::invalid_argument(who + ": radius must be > 0, got " + std::to_string(p.radius));
    // Bounds that keep the cell ranges of the coverage within int: a sphere no larger than the
    // lattice, its centre within one lattice length of it.
    const int longest = std::max({n[0], n[1], n[2]});
    if (!(p.radius <= longest))
      throw std::invalid_argument(who + ": radius must be at most the longest lattice side (" +
                                  std::to_string(longest) + " cells), got " + std::to_string(p.radius));
    for (int a = 0; a < 3; ++a)
      if (!(p.position[a] >= -double(n[a]) && p.position[a] <= 2.0 * n[a]))
        throw std::invalid_argument(who + ": position on axis " + std::to_string(a) +
                                    " must be within one lattice length of the lattice [" + std::to_string(-n[a]) +
                                    ", " + std::to_string(2 * n[a]) + "] cells, got " + std::to_string(p.position[a]));
    if (method == SolidFractionMethod::kLinear && !(p.radius > std::sqrt(0.5)))
      throw std::invalid_argument(who + ": radius must be > 1/sqrt(2) cells for SolidFractionMethod::kLinear, got " +
                                  std::to_string(p.radius));
    for (int a = 0; a < 3; ++a)
      if (g.periodic[a] && !(2 * p.radius < n[a]))
        throw std::invalid_argument(who + ": radius must be < n/2 on a periodic axis (axis " + std::to_string(a) +
                                    ", n = " + std::to_string(n[a]) + "), got " + std::to_string(p.radius));
  }
}

namespace {

// wrap_index without a division for the indices of a sphere's box (nearly all within [0, n)).
inline int wrap_near(int i, int n) {
  if (static_cast<unsigned>(i) < static_cast<unsigned>(n)) return i;
  if (i < 0 && i >= -n) return i + n;
  if (i >= n && i < 2 * n) return i - n;
  return wrap_index(i, n);
}

// Adds particle p's share eps to the cell, keeping the kMaxParticlesPerCell largest shares.
void add_entry(CoveredCell& c, const CoverEntry& e, std::int64_t& dropped) {
  c.eps_total += e.eps;
  if (c.count < kMaxParticlesPerCell) {
    c.entry[static_cast<std::size_t>(c.count++)] = e;
    return;
  }
  ++dropped;
  auto smallest = std::min_element(c.entry.begin(), c.entry.end(),
                                   [](const CoverEntry& a, const CoverEntry& b) { return a.eps < b.eps; });
  if (smallest->eps < e.eps) *smallest = e;
}

}  // namespace

namespace {

constexpr std::int64_t kMinParticlesForThreads = 16;

// The previous cells' slots back to -1, from the compact keys (the records are 336 B apart).
void clear_slots(Coverage& coverage, int threads) {
  const std::int64_t nk = static_cast<std::int64_t>(coverage.keys.size());
  const CoveredKey* keys = coverage.keys.data();
  std::int32_t* slot = coverage.slot.data();
#pragma omp parallel for schedule(static) num_threads(threads) if (nk >= 4096)
  for (std::int64_t k = 0; k < nk; ++k) slot[keys[k].cell] = -1;
}

// Weights of one cell, Eq. 10 (see the header for the eps_t > 1 case); eps_total and count set.
// t = tau - 1/2.
inline void weigh(CoveredCell& c, double t) {
  const double denominator = (1.0 - std::min(c.eps_total, 1.0)) + t;
  double b = 0;
  for (int e = 0; e < c.count; ++e) {
    CoverEntry& entry = c.entry[static_cast<std::size_t>(e)];
    entry.weight = entry.eps * t / denominator;
    b += entry.weight;
  }
  if (b > 1.0) {
    const double scale = 1.0 / b;
    b = 0;
    for (int e = 0; e < c.count; ++e) {
      CoverEntry& entry = c.entry[static_cast<std::size_t>(e)];
      entry.weight *= scale;
      b += entry.weight;
    }
  }
  c.weight = b;
}

// 1. The cells particle p covers (eps > 0), in the order of the loops: z, y, x over the sphere's
// box, each row cut to the chord within the method's reach.
void find_cells(const Geometry& g, const ParticleState& p, SolidFractionMethod method, int sampling_points,
                std::vector<CoverCandidate>& list) {
  const int n[3] = {g.nx, g.ny, g.nz};
  const bool no_solids = g.fluid_cells == g.cells;
  list.clear();
  const double offset = method == SolidFractionMethod::kLinear ? jones_williams_offset(p.radius) : 0.0;
  // Beyond this distance from the centre the method gives eps = 0 (coverage_reach), so those
  // cells are skipped before the square root.
  const double reach = coverage_reach(method, p.radius);
  const double reach2 = reach * reach;
  // Cell range per axis (unwrapped indices): centres within R + 1 of the centre. On a periodic
  // axis the index wraps (periodic images); a range wider than the axis is cut to the n cells
  // centred on the particle, so every cell is seen once, from its nearest image.
  int lo[3], hi[3];
  for (int a = 0; a < 3; ++a) {
    const double x = p.position[a];
    lo[a] = static_cast<int>(std::floor(x - p.radius - 1.0));
    hi[a] = static_cast<int>(std::floor(x + p.radius + 1.0));
    if (g.periodic[a]) {
      if (hi[a] - lo[a] + 1 > n[a]) {
        lo[a] = static_cast<int>(std::ceil(x - 0.5 * n[a] - 0.5));
        hi[a] = lo[a] + n[a] - 1;
      }
    } else {
      lo[a] = std::max(lo[a], 0);
      hi[a] = std::min(hi[a], n[a] - 1);
    }
  }
  for (int k = lo[2]; k <= hi[2]; ++k)
    for (int j = lo[1]; j <= hi[1]; ++j) {
      const double ry = j + 0.5 - p.position[1], rz = k + 0.5 - p.position[2];
      const double rest = reach2 - (ry * ry + rz * rz);
      if (!(rest > 0)) continue;
      const int y = wrap_near(j, n[1]), z = wrap_near(k, n[2]);
      const std::int64_t row = static_cast<std::int64_t>(g.nx) * (y + static_cast<std::int64_t>(g.ny) * z);
      // The chord, one cell wider on each side than r_x^2 < rest needs (the test below decides).
      const double half = std::sqrt(rest);
      const int i0 = std::max(lo[0], static_cast<int>(std::floor(p.position[0] - 0.5 - half)) - 1);
      const int i1 = std::min(hi[0], static_cast<int>(std::ceil(p.position[0] - 0.5 + half)) + 1);
      for (int i = i0; i <= i1; ++i) {
        const std::array<double, 3> r{i + 0.5 - p.position[0], ry, rz};
        const double r2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
        if (!(r2 < reach2)) continue;
        // The linear rule (the default) inline, the others through cell_solid_fraction.
        const double eps = method == SolidFractionMethod::kLinear
                               ? linear_solid_fraction(std::sqrt(r2), p.radius, offset)
                               : cell_solid_fraction(method, r, p.radius, offset, sampling_points);
        if (!(eps > 0)) continue;
        const int x = wrap_near(i, n[0]);
        const std::int64_t cell = row + x;
        if (!no_solids && g.solid[static_cast<std::size_t>(cell)]) continue;
        list.push_back(CoverCandidate{cell, eps, {i, j, k}});
      }
    }
}

// 2. In particle order, serially: a slot for each newly reached cell and each candidate's place
// (cell, entry) in it, a few bytes per candidate, so that the covered-cell order and each cell's
// entries are those of a serial build whatever the thread count. True when some cell has more
// than kMaxParticlesPerCell particles.
bool assign_slots(std::int64_t np, Coverage& coverage) {
  std::vector<std::vector<CoverCandidate>>& found = coverage.scratch;
  std::vector<std::int32_t>& count = coverage.entry_count;
  std::vector<std::int32_t>& shared = coverage.shared_cells;
  count.clear();
  shared.clear();
  bool overfull = false;
  for (std::int64_t pi = 0; pi < np; ++pi) {
    std::vector<CoverCandidate>& list = found[static_cast<std::size_t>(pi)];
    const std::size_t nl = list.size();
    constexpr std::size_t kAhead = 16;  // the slot map is out of cache after a sweep: its misses overlap
    for (std::size_t i = 0; i < std::min(nl, kAhead); ++i)
      __builtin_prefetch(&coverage.slot[static_cast<std::size_t>(list[i].cell)], 1);
    for (std::size_t i = 0; i < nl; ++i) {
      if (i + kAhead < nl) __builtin_prefetch(&coverage.slot[static_cast<std::size_t>(list[i + kAhead].cell)], 1);
      CoverCandidate& cand = list[i];
      std::int32_t& slot = coverage.slot[static_cast<std::size_t>(cand.cell)];
      if (slot < 0) {
        slot = static_cast<std::int32_t>(count.size());
        count.push_back(0);
      }
      cand.target = slot;
      cand.rank = count[static_cast<std::size_t>(slot)]++;
      if (cand.rank == 1) shared.push_back(slot);
      overfull = overfull || cand.rank >= kMaxParticlesPerCell;
    }
  }
  return overfull;
}

// 3. The covered cells' records from the candidates and their places (parallel, or serially
// keeping the largest shares when a cell is overfull).
class CellRecords {
 public:
  CellRecords(const Geometry& g, const std::vector<ParticleState>& particles, double tau, Coverage& coverage)
      : g_(g),
        particles_(particles),
        t_(tau - 0.5),
        coverage_(coverage),
        n_{g.nx, g.ny, g.nz},
        no_solids_(g.fluid_cells == g.cells) {
    const std::size_t nc = coverage.entry_count.size();
    coverage.cells.resize(nc);  // kept elements are overwritten below
    coverage.keys.resize(nc);
    cells_ = coverage.cells.data();
    keys_ = coverage.keys.data();
  }

  void fill(std::int64_t np, int threads) {
    const std::vector<std::vector<CoverCandidate>>& found = coverage_.scratch;
    const std::vector<std::int32_t>& count = coverage_.entry_count;
    CoveredCell* const cells = cells_;
    const double t = t_;
#pragma omp parallel for schedule(dynamic, 4) num_threads(threads) if (np >= kMinParticlesForThreads)
    for (std::int64_t pi = 0; pi < np; ++pi)
      for (const CoverCandidate& cand : found[static_cast<std::size_t>(pi)]) {
        CoveredCell& c = cells[cand.target];  // threads write different entries of a shared cell
        c.entry[static_cast<std::size_t>(cand.rank)] = entry_of(pi, cand);
        if (cand.rank > 0) continue;
        header(c, cand);
        c.count = count[static_cast<std::size_t>(cand.target)];
        if (c.count == 1) {  // most cells: complete here
          c.eps_total = cand.eps;
          weigh(c, t);
        }
      }
    // Cells of several particles, once all their entries are in: eps_t in particle order (as
    // add_entry sums it), then the weights.
    const std::vector<std::int32_t>& shared = coverage_.shared_cells;
    const std::int64_t ns = static_cast<std::int64_t>(shared.size());
#pragma omp parallel for schedule(static) num_threads(threads) if (ns >= 2048)
    for (std::int64_t k = 0; k < ns; ++k) {
      CoveredCell& c = cells[shared[static_cast<std::size_t>(k)]];
      double eps_total = 0;
      for (int e = 0; e < c.count; ++e) eps_total += c.entry[static_cast<std::size_t>(e)].eps;
      c.eps_total = eps_total;
      weigh(c, t);
    }
  }

  // More than kMaxParticlesPerCell particles in some cell (a DEM failure, rare): serially, in
  // particle order, keeping the largest shares.
  void fill_overfull(std::int64_t np) {
    for (std::int64_t pi = 0; pi < np; ++pi)
      for (const CoverCandidate& cand : coverage_.scratch[static_cast<std::size_t>(pi)]) {
        CoveredCell& c = cells_[cand.target];
        if (cand.rank == 0) {
          c = CoveredCell{};
          header(c, cand);
        }
        add_entry(c, entry_of(pi, cand), coverage_.dropped_entries);
      }
    const std::int64_t nc = static_cast<std::int64_t>(coverage_.cells.size());
    for (std::int64_t k = 0; k < nc; ++k) weigh(cells_[k], t_);
  }

 private:
  // Without solid cells, a cell at least one cell away from every wall has no boundary link:
  // its mask is 0 without the 18 neighbour lookups of link_mask.
  std::uint32_t mask_of(int x, int y, int z) const {
    const int c[3] = {x, y, z};
    bool interior = no_solids_;
    for (int a = 0; a < 3 && interior; ++a)
      if (!g_.periodic[a] && (c[a] < 1 || c[a] > n_[a] - 2)) interior = false;
    return interior ? 0u : link_mask(g_, x, y, z);
  }
  // Entry of particle p for a candidate (offset from the image the loops used; u_s = v + w x r).
  CoverEntry entry_of(std::int64_t pi, const CoverCandidate& cand) const {
    CoverEntry e;
    if (pi >= static_cast<std::int64_t>(particles_.size())) {  // a static wall cell: at rest, no load
      e.particle = -1;
      e.eps = cand.eps;
      return e;
    }
    const ParticleState& p = particles_[static_cast<std::size_t>(pi)];
    e.particle = static_cast<std::int32_t>(pi);
    e.eps = cand.eps;
    for (int a = 0; a < 3; ++a) e.offset[static_cast<std::size_t>(a)] = cand.index[a] + 0.5 - p.position[a];
    const auto& r = e.offset;
    const auto& w = p.angular_velocity;
    e.solid_velocity = {p.velocity[0] + w[1] * r[2] - w[2] * r[1], p.velocity[1] + w[2] * r[0] - w[0] * r[2],
                        p.velocity[2] + w[0] * r[1] - w[1] * r[0]};
    return e;
  }
  void header(CoveredCell& c, const CoverCandidate& cand) const {
    c.cell = cand.cell;
    c.x = wrap_near(cand.index[0], n_[0]);
    c.y = wrap_near(cand.index[1], n_[1]);
    c.z = wrap_near(cand.index[2], n_[2]);
    c.link_mask = mask_of(c.x, c.y, c.z);
    keys_[cand.target] = CoveredKey{c.cell, c.x, c.y, c.z, c.link_mask};
  }

  const Geometry& g_;
  const std::vector<ParticleState>& particles_;
  const double t_;
  Coverage& coverage_;
  const int n_[3];
  const bool no_solids_;
  CoveredCell* cells_ = nullptr;
  CoveredKey* keys_ = nullptr;
};

}  // namespace

void build_coverage(const Geometry& g, const std::vector<ParticleState>& particles, SolidFractionMethod method,
                    int sampling_points, double tau, Coverage& coverage, int threads,
                    const std::vector<CoverCandidate>& fixed) {
  if (coverage.slot.empty() && (!particles.empty() || !fixed.empty()))
    coverage.slot.assign(static_cast<std::size_t>(g.cells), -1);
  clear_slots(coverage, threads);
  coverage.dropped_entries = 0;
  const std::int64_t np = static_cast<std::int64_t>(particles.size());
  const std::int64_t lists = np + (fixed.empty() ? 0 : 1);
  std::vector<std::vector<CoverCandidate>>& found = coverage.scratch;
  if (found.size() < static_cast<std::size_t>(lists)) found.resize(static_cast<std::size_t>(lists));
  if (!fixed.empty()) found[static_cast<std::size_t>(np)] = fixed;  // the walls' list, after the particles
#pragma omp parallel for schedule(dynamic, 4) num_threads(threads) if (np >= kMinParticlesForThreads)
  for (std::int64_t pi = 0; pi < np; ++pi)
    find_cells(g, particles[static_cast<std::size_t>(pi)], method, sampling_points,
               found[static_cast<std::size_t>(pi)]);
  const bool overfull = assign_slots(lists, coverage);
  CellRecords records(g, particles, tau, coverage);
  if (!overfull)
    records.fill(lists, threads);
  else
    records.fill_overfull(lists);
}

}  // namespace fluid
