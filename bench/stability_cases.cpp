// The stability map's sweep cases (stability_cases.hpp).
#include "stability_cases.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <random>
#include <sstream>
#include <vector>

#include "duct.hpp"
#include "stability.hpp"  // abraham_cd

namespace bench {
namespace {

constexpr double kPi = std::numbers::pi;

std::string g17(double v) {
  char b[40];
  std::snprintf(b, sizeof b, "%.17g", v);
  return b;
}

// Peak velocity of a square duct of full width w [m] per unit G / mu (exact series).
double duct_peak_per_g_over_mu(double w) { return coord::duct_velocity(0, 0, 0.5 * w, 0.5 * w, 1.0); }

}  // namespace

DuctSetup duct_scene(const DuctPoint& p) {
  const double dx = 1e-6, nu = 1e-6, rho = 1000;
  const double dt = (p.tau - 0.5) * dx * dx / (3 * nu);
  const double nu_lat = (p.tau - 0.5) / 3;
  const double w = p.width * dx;
  const double u_si = p.u_lattice * dx / dt;
  const double G = u_si * rho * nu / duct_peak_per_g_over_mu(w);
  // Slowest start-up mode of the square duct decays at 2 pi^2 nu / W^2 (lattice units).
  const double rate = 2 * kPi * kPi * nu_lat / (double(p.width) * p.width);
  std::int64_t steps = std::int64_t(std::ceil(p.efolds / rate));
  DuctSetup s;
  s.steady = steps <= p.max_steps;
  steps = std::min(steps, p.max_steps);
  steps = std::max<std::int64_t>(10, (steps + 9) / 10 * 10);  // ten health checks (report rows)
  s.steps = steps;
  s.efolds_run = steps * rate;
  std::ostringstream t;
  t << "# Stability map, duct flow (bench/stability_cases.cpp): tau " << p.tau << ", exact peak lattice velocity "
    << p.u_lattice << "\n"
    << "name: \"stability map: duct tau " << p.tau << " u " << p.u_lattice << "\"\n"
    << "domain { size { x: " << g17(p.length * dx) << " y: " << g17(w) << " z: " << g17(w) << " } periodic_x: true }\n"
    << "fluid { density: " << rho << " kinematic_viscosity: " << g17(nu) << " dx: " << g17(dx) << " tau: " << g17(p.tau)
    << " pressure_gradient { x: " << g17(G) << " } threads: 1 }\n"
    << "time { steps: " << steps << " }\n"
    << "output { field_interval: " << steps << " report_interval: " << steps / 10
    << " write_initial: false duct_error_plane: 0 }\n";
  s.text = t.str();
  return s;
}

SphereSetup sphere_scene(const SpherePoint& p) {
  const double dx = 1e-4, nu = 1e-6, rho = 1000;
  const double dt = (p.tau - 0.5) * dx * dx / (3 * nu);
  const double d = p.diameter_cells * dx;
  const double u_t = p.re_p * nu / d;
  const double cd = coord::stability::abraham_cd(p.re_p);
  const double g = 3 * cd * u_t * u_t / (4 * d * std::abs(p.density_ratio - 1));
  // Relaxation time with the added mass and the drag at re_p: (r + 1/2) d^2 / (18 nu) * 24 / (C_D Re).
  const double t_p = (p.density_ratio + 0.5) * d * d / (18 * nu) * 24 / (cd * p.re_p);
  const double T = p.relaxation_times * t_p;
  std::int64_t steps = std::max<std::int64_t>(200, std::int64_t(std::ceil(T / dt)));
  steps = (steps + 49) / 50 * 50;
  const int n_side = int(std::lround(p.box_diameters * p.diameter_cells));
  const double travel = u_t * steps * dt;
  const int n_z = std::max(n_side, int(std::ceil(travel / dx + 4.0 * p.diameter_cells)));
  const double start = 1.5 * d;
  const double z0 = p.density_ratio > 1 ? n_z * dx - start : start;
  const double m = p.density_ratio * rho * kPi / 6 * d * d * d;
  const double sub = dt / 100;
  const double k = m / (900 * sub * sub);  // contact time sqrt(m/k) = 30 DEM steps
  SphereSetup s;
  s.u_ref = u_t;
  s.u_ref_lattice = u_t * dt / dx;
  s.dx = dx;
  s.dt = dt;
  s.steps = steps;
  std::ostringstream t;
  t << "# Stability map, settling sphere (bench/stability_cases.cpp): tau " << p.tau << ", density ratio "
    << p.density_ratio << ", Re_p " << p.re_p << " (Abraham terminal speed " << u_t << " m/s)\n"
    << "name: \"stability map: sphere tau " << p.tau << " ratio " << p.density_ratio << " Re " << p.re_p << "\"\n"
    << "domain { size { x: " << g17(n_side * dx) << " y: " << g17(n_side * dx) << " z: " << g17(n_z * dx) << " } }\n"
    << "gravity { z: " << g17(-g) << " }\n"
    << "fluid { density: " << rho << " kinematic_viscosity: " << g17(nu) << " dx: " << g17(dx) << " tau: " << g17(p.tau)
    << " threads: 1 }\n"
    << "particles {\n  normal_stiffness: " << g17(k) << " restitution: 0.5 friction: 0.3\n"
    << "  particle { radius: " << g17(0.5 * d) << " density: " << g17(p.density_ratio * rho)
    << " position { x: " << g17(0.5 * n_side * dx) << " y: " << g17(0.5 * n_side * dx) << " z: " << g17(z0)
    << " } }\n}\n"
    << "time { steps: " << steps << " }\n"
    << "output { field_interval: " << steps << " particle_interval: " << steps << " report_interval: " << steps / 50
    << " write_initial: false }\n";
  s.text = t.str();
  return s;
}

SuspensionSetup suspension_scene(const SuspensionPoint& p) {
  const double dx = 1e-6, nu = 1e-6, rho = 1000, r = 2.5e-6;
  const int nx = 40, nw = 18;
  const double dt = (p.tau - 0.5) * dx * dx / (3 * nu);
  const double u_si = p.u_lattice * dx / dt;
  const double G = u_si * rho * nu / duct_peak_per_g_over_mu(nw * dx);
  const double box = double(nx) * nw * nw * dx * dx * dx, vp = 4.0 / 3.0 * kPi * r * r * r;
  // Slots: 7 along x (pitch 5.71 um, periodic), 3 x 3 across at 3.1, 9.0, 14.9 um (0.6 um from
  // the walls, 0.9 um apart).
  struct Slot {
    double x, y, z;
  };
  std::vector<Slot> slots;
  const double yz[3] = {3.1e-6, 9.0e-6, 14.9e-6};
  for (int i = 0; i < 7; ++i)
    for (double y : yz)
      for (double z : yz) slots.push_back({(i + 0.5) * nx * dx / 7, y, z});
  std::mt19937 rng(20240611);
  std::shuffle(slots.begin(), slots.end(), rng);
  const int n = std::clamp(int(std::lround(p.solid_fraction * box / vp)), 1, int(slots.size()));
  SuspensionSetup s;
  s.particles = n;
  s.solid_fraction = n * vp / box;
  std::ostringstream t;
  t << "# Stability map, adhesive suspension (bench/stability_cases.cpp): surface energy " << p.surface_energy
    << " J/m^2, solid fraction " << s.solid_fraction << " (" << n << " particles)\n"
    << "name: \"stability map: suspension gamma " << p.surface_energy << " phi " << p.solid_fraction << "\"\n"
    << "domain { size { x: " << g17(nx * dx) << " y: " << g17(nw * dx) << " z: " << g17(nw * dx)
    << " } periodic_x: true }\n"
    << "gravity { z: -9.81 }\n"
    << "fluid { density: " << rho << " kinematic_viscosity: " << g17(nu) << " dx: " << g17(dx) << " tau: " << g17(p.tau)
    << " pressure_gradient { x: " << g17(G) << " } threads: 1 }\n"
    << "particles {\n  contact_model: JKR youngs_modulus: 0.99e9 poisson_ratio: 0.31 surface_energy: "
    << g17(p.surface_energy)
    << "\n  restitution: 0.6 friction: 0.3 critical_rolling_angle: 0.01 non_adhesive_walls: \"y\"\n";
  std::uniform_real_distribution<double> v(-p.initial_speed, p.initial_speed);
  for (int i = 0; i < n; ++i) {
    const double vx = v(rng), vy = v(rng), vz = v(rng);
    t << "  particle { radius: " << g17(r) << " density: 1400 position { x: " << g17(slots[i].x)
      << " y: " << g17(slots[i].y) << " z: " << g17(slots[i].z) << " } velocity { x: " << g17(vx) << " y: " << g17(vy)
      << " z: " << g17(vz) << " } }\n";
  }
  t << "}\n"
    << "time { steps: " << p.steps << " }\n"
    << "output { field_interval: " << p.steps << " particle_interval: " << p.steps
    << " report_interval: " << std::max<std::int64_t>(1, p.steps / 20) << " write_initial: false }\n";
  s.text = t.str();
  return s;
}

}  // namespace bench
