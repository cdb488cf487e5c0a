// Fully developed flow in a rectangular duct: the exact series of physics.md section 2
// (the paper's Eq. 24 written about the duct centre), and the relative L2 error of a
// simulated cross-section against it.
#pragma once

#include <vector>

namespace coord {

// u(y, z) for the duct -a <= y <= a, -b <= z <= b driven by G = -dp/dx; g_over_mu = G / mu.
// The series is summed until the next term is below 1e-15 of the running value.
double duct_velocity(double y, double z, double a, double b, double g_over_mu);

struct DuctComparison {
  double l2_error = 0;      // sqrt(sum (u - u_exact)^2 / sum u_exact^2) over the cells
  double max_velocity = 0;  // largest simulated u
  double exact_max_velocity = 0;
};

// `ux` is one cross-section [z][y] (ny*nz values, SI) of a duct whose walls lie on the faces of
// the ny x nz cells of size dx (cell centres at (j + 1/2) dx).
DuctComparison compare_duct(const std::vector<double>& ux, int ny, int nz, double dx, double g_over_mu);

}  // namespace coord
