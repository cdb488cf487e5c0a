// Plane Poiseuille flow in a slot between two parallel triangulated walls inclined to the
// lattice: the solid cells come from geom::mark_solid_surfaces (a staircase), the flow from the
// lattice Boltzmann library, driven by a body force along the slot. The flux per unit width
// against the exact q = G h^3 / (12 mu) at 10 and 20 cells across, at 30 and 45 degrees, with an
// aligned slot (0 degrees, walls on cell faces) as the control of the method.
//
// The box is periodic in x, y and z and holds one slot: its walls are the lines through the
// torus along the box's diagonal (Lx, Lz), at theta = atan(Lz / Lx) to x, one period of which
// is the strip from (x, z) = P0 to P0 + (Lx, Lz), so the walls tile with their periodic images.
// Slots repeat every S = Lx Lz / sqrt(Lx^2 + Lz^2) across; between them lies solid. 45 degrees
// is a square box; 30 degrees has an irrational tangent, so the box 71 x 41 gives atan(41/71) =
// 30.0049 degrees (the flux of a plane slot does not depend on its angle; only the staircase does).
//
// Flux: in the steady state the flux per unit width q is the same across every section, so the
// integral of u . t over the box, one slot's length l = sqrt(Lx^2 + Lz^2) (Lx for the aligned
// slot) times Ly times q, gives q = sum_cells u . t / (l Ly) without interpolation.
//
// tau = 1/2 + sqrt(2)/4: half-way bounce-back on flat walls gives the parabola plus a uniform slip
// g (16 L - 3) / (24 nu), L = (tau - 1/2)^2 (physics.md section 2), and the cell sum of a
// parabola exceeds its integral by g h / (24 nu); at L = 1/8 the two cancel and the aligned slot's
// flux is exact. The inclined slots' error is then the staircase's.
#include <gtest/gtest.h>

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <numbers>
#include <string>
#include <vector>

#include "fluid/fluid.hpp"
#include "geometry/channel.hpp"
#include "geometry/solid_cells.hpp"

namespace {

struct SlotCase {
  const char* name;
  int lx, lz;  // box in cells (Ly = 1)
  bool aligned;
  double h;  // aperture, cells
};

struct SlotFlow {
  double q = 0, q_exact = 0, h_cells = 0;  // measured flux, exact flux, fluid cells / (l Ly)
  std::int64_t steps = 0;
};

// The slot whose lower wall passes through (x, z) = (0, z0); `smooth`: the cut cells carry their
// solid fraction (FluidSetup::wall_cells) instead of the staircase. The flux sums the velocity of
// every non-solid cell: in a cut cell the mixture's, the solid at rest included.
SlotFlow run_slot(const SlotCase& c, double z0, bool smooth = false, double tau = 0.5 + std::sqrt(2.0) / 4) {
  const int ly = 1;
  const Eigen::Vector2d period = c.aligned ? Eigen::Vector2d(c.lx, 0) : Eigen::Vector2d(c.lx, c.lz);
  const double length = period.norm();
  const Eigen::Vector2d t = period / length, n{-t.y(), t.x()};
  // The walls in 4 segments each, the upper one h along the normal.
  const Eigen::Vector2d p0{0, z0};
  std::vector<Eigen::Vector2d> lower, upper;
  for (int k = 0; k <= 4; ++k) {
    lower.push_back(p0 + period * (k / 4.0));
    upper.push_back(p0 + c.h * n + period * (k / 4.0));
  }
  std::vector<std::uint8_t> solid;
  const std::vector<geom::Surface> walls = {geom::extruded_polyline("lower", lower, 0, ly, true),
                                            geom::extruded_polyline("upper", upper, 0, ly, false)};
  geom::mark_solid_surfaces(solid, c.lx, ly, c.lz, {0, 0, 0}, 1, walls, {true, true, true});
  std::vector<std::int64_t> wall_cells;
  std::vector<double> wall_fraction;
  if (smooth)
    for (const geom::CellFraction& f :
         geom::cut_cell_fractions(c.lx, ly, c.lz, {0, 0, 0}, 1, walls, {true, true, true}, 8)) {
      solid[std::size_t(f.cell)] = 0;
      if (f.solid <= 0) continue;
      wall_cells.push_back(f.cell);
      wall_fraction.push_back(f.solid);
    }

  fluid::FluidSetup s;
  s.nx = c.lx;
  s.ny = ly;
  s.nz = c.lz;
  s.periodic = {true, true, true};
  s.tau = tau;
  const double nu = (s.tau - 0.5) / 3;
  const double g = 8 * nu * 0.01 / (c.h * c.h);  // u_max = 0.01: Mach effects ~1e-4 of u
  s.body_force = {g * t.x(), 0, g * t.y()};
  s.solid = solid;
  s.wall_cells = wall_cells;
  s.wall_fraction = wall_fraction;
  auto solver = fluid::make_fluid_solver(s, fluid::Precision::kDouble);

  SlotFlow out;
  out.q_exact = g * c.h * c.h * c.h / (12 * nu);
  double fluid_cells = 0;
  for (const auto f : solid) fluid_cells += f == 0;
  for (const double f : wall_fraction) fluid_cells -= f;
  out.h_cells = fluid_cells / (length * ly);
  auto flux = [&] {
    const std::vector<double> u = solver->fields().velocity;
    double sum = 0;
    for (std::size_t i = 0; i < u.size(); i += 3) sum += u[i] * t.x() + u[i + 2] * t.y();
    return sum / (length * ly);
  };
  // Slowest mode: h^2 / (pi^2 nu), 350 steps at h = 20. Stop when the flux changes by less than
  // 1e-10 of itself over 200 steps: the remainder is then below 1e-10 / (1 - exp(-200/350)) ~ 2.3e-10.
  double previous = 0;
  const std::int64_t chunk = 200, max_steps = 200000;
  for (out.steps = chunk; out.steps <= max_steps; out.steps += chunk) {
    solver->advance(chunk);
    out.q = flux();
    if (std::abs(out.q - previous) <= 1e-10 * std::abs(out.q)) return out;
    previous = out.q;
  }
  ADD_FAILURE() << c.name << ": not steady after " << max_steps << " steps";
  return out;
}

class SlotFlux : public ::testing::TestWithParam<SlotCase> {};

struct Range {
  double lo = std::numeric_limits<double>::infinity(), hi = -std::numeric_limits<double>::infinity(), sum = 0;
  int n = 0;
  void add(double v) {
    lo = std::min(lo, v);
    hi = std::max(hi, v);
    sum += v;
    ++n;
  }
  double mean() const { return sum / n; }
};

TEST_P(SlotFlux, StaircaseFluxLiesInTheBracketOfItsCells) {
  const SlotCase c = GetParam();
  const double theta = c.aligned ? 0.0 : std::atan2(double(c.lz), double(c.lx));
  // The aligned slot's walls lie on cell faces (z0 = 4). An inclined staircase depends on where
  // the slot sits on the lattice (at 45 degrees every column holds the same number of fluid
  // cells, floor or ceil of h sqrt 2), so 8 positions z0 = 0.3 + m/8; none puts a centre on a
  // wall (z0 is not a whole number, nor j/142 at slope 41/71; the upper wall is h / cos off).
  std::vector<double> offsets = {4.0};
  if (!c.aligned) {
    offsets.clear();
    for (int m = 0; m < 8; ++m) offsets.push_back(0.3 + m / 8.0);
  }
  Range error, aperture, cells;
  for (const double z0 : offsets) {
    const SlotFlow f = run_slot(c, z0);
    const double e = f.q / f.q_exact - 1;
    error.add(e);
    aperture.add(c.h * std::cbrt(f.q / f.q_exact) - c.h);  // the aperture with this exact flux, minus h
    cells.add(f.h_cells - c.h);
    if (c.aligned) {
      // Walls on cell faces: the discrete solution is exact at this tau (header), so only the
      // steady-state remainder (< 2.3e-10) and round-off (~1e-13) are left: 1e-8 with margin.
      EXPECT_LT(std::abs(e), 1e-8);
      continue;
    }
    // The bracket the staircase allows. Half-way bounce-back puts the walls on the faces of the
    // fluid cells' cubes, and a fluid cell is one whose centre is in the slot. A cube reaches
    // c = (|sin| + |cos|) dx / 2 from its centre along the wall normal, so the fluid cubes cover
    // the slot narrowed by c on each side and stay inside the slot widened by c on each side. The
    // Stokes flux grows with the domain (the smaller domain's flow is admissible in the larger
    // one's variational principle), so the staircase's flux lies between those of apertures
    // h - 2c and h + 2c: 1.37 dx at 30 degrees, 1.41 dx at 45 (a cube's corner, not its face, is
    // the farthest point: h +- dx is not a bound for an inclined wall). The lattice's own error
    // on the staircase comes on top; it is small against this bracket.
    const double reach = std::abs(std::sin(theta)) + std::abs(std::cos(theta));
    const double q_lo = f.q_exact * std::pow((c.h - reach) / c.h, 3);
    const double q_hi = f.q_exact * std::pow((c.h + reach) / c.h, 3);
    EXPECT_GT(f.q, q_lo) << "z0 " << z0;
    EXPECT_LT(f.q, q_hi) << "z0 " << z0;
  }
  RecordProperty("flux_error_mean", std::to_string(error.mean()));
  RecordProperty("flux_error_min", std::to_string(error.lo));
  RecordProperty("flux_error_max", std::to_string(error.hi));
  std::printf(
      "slot %-7s (%7.4f deg, box %2d x %2d), h = %2.0f dx, %d positions: flux error mean %+.3f %% (%+.3f .. %+.3f); "
      "effective aperture - h %+.3f dx (%+.3f .. %+.3f); fluid cells per length - h %+.3f dx (%+.3f .. %+.3f); "
      "largest |error| %.1e\n",
      c.name, theta * 180 / std::numbers::pi, c.lx, c.lz, c.h, error.n, 100 * error.mean(), 100 * error.lo,
      100 * error.hi, aperture.mean(), aperture.lo, aperture.hi, cells.mean(), cells.lo, cells.hi,
      std::max(-error.lo, error.hi));
}

INSTANTIATE_TEST_SUITE_P(Staircase, SlotFlux,
                         ::testing::Values(SlotCase{"aligned", 2, 18, true, 10}, SlotCase{"aligned", 2, 28, true, 20},
                                           SlotCase{"30deg", 71, 41, false, 10}, SlotCase{"30deg", 71, 41, false, 20},
                                           SlotCase{"45deg", 40, 40, false, 10}, SlotCase{"45deg", 40, 40, false, 20}),
                         [](const auto& info) {
                           return std::string(info.param.name) + "_h" + std::to_string(int(info.param.h));
                         });

// Smooth walls: the cut cells carry the solid share of their volume (8^3 sample points) through
// the IMB collision (FluidSetup::wall_cells, Noble & Torczynski 1998) instead of the staircase.
// The bound: the flux within 2 % of exact at 20 cells across, here at three positions on
// the lattice and at the staircase's tau and the paper's 0.65. At 10 cells the figures are printed.
TEST(SmoothSlotFlux, InclinedSlotsCarryTheExactFluxToTwoPercentAtTwentyCells) {
  for (const double tau : {0.5 + std::sqrt(2.0) / 4, 0.65})
    for (const SlotCase c : {SlotCase{"30deg", 71, 41, false, 10}, SlotCase{"30deg", 71, 41, false, 20},
                             SlotCase{"45deg", 40, 40, false, 10}, SlotCase{"45deg", 40, 40, false, 20}}) {
      Range error;
      for (const double z0 : {0.3, 0.55, 0.8}) {
        const SlotFlow f = run_slot(c, z0, true, tau);
        error.add(f.q / f.q_exact - 1);
        if (c.h == 20) {
          EXPECT_LT(std::abs(f.q / f.q_exact - 1), 0.02) << c.name << " tau " << tau << " z0 " << z0;
        }
      }
      std::printf("smooth walls, tau %.3f, slot %-5s h = %2.0f dx: flux error mean %+.3f %% (%+.3f .. %+.3f)\n", tau,
                  c.name, c.h, 100 * error.mean(), 100 * error.lo, 100 * error.hi);
    }
}

}  // namespace
