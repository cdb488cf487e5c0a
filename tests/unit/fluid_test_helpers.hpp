// Helpers shared by the fluid unit tests.
#pragma once

#include <array>
#include <cstdint>
#include <random>
#include <vector>

#include "bgk_guo.hpp"
#include "fluid/fluid.hpp"
#include "d3q19.hpp"

namespace fluid_test {

// Populations near equilibrium (rho ~ 1, |u| ~ 0.05) plus 1e-3 noise: positive, stable, and far
// from any symmetric state that could hide an indexing error. Layout f[q * cells + c].
inline std::vector<double> random_populations(std::int64_t cells, unsigned seed) {
  constexpr int kQ = fluid::D3Q19::kQ;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  std::vector<double> f(static_cast<std::size_t>(kQ * cells));
  for (std::int64_t c = 0; c < cells; ++c) {
    const double rho = 1.0 + 0.05 * uni(rng);
    const double u[3] = {0.05 * uni(rng), 0.05 * uni(rng), 0.05 * uni(rng)};
    for (int q = 0; q < kQ; ++q)
      f[q * cells + c] = fluid::equilibrium_textbook<double>(q, rho, u) * (1.0 + 1e-3 * uni(rng));
  }
  return f;
}

// A lattice of nx x ny x nz cells with these periodic axes, tau and body force (the rest default).
inline fluid::FluidSetup lattice_setup(int nx, int ny, int nz, std::array<bool, 3> periodic, double tau,
                                       std::array<double, 3> body_force) {
  fluid::FluidSetup s;
  s.nx = nx;
  s.ny = ny;
  s.nz = nz;
  s.periodic = periodic;
  s.tau = tau;
  s.body_force = body_force;
  return s;
}

}  // namespace fluid_test
