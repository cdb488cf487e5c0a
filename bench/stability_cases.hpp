// The stability map's sweep cases (bench/bench_stability_map, tests/long/test_stability_map): the
// scenes of a duct flow, a settling sphere and an adhesive suspension at a point of the sweep. The
// map they measure (data/stability_map.csv) is read by the coordinator (coordinator/stability.hpp),
// whose SetUp puts a scene on the same axes: tau, peak lattice velocity, density ratio, particle
// Reynolds number (Abraham's terminal speed, coord::stability::abraham_cd), surface energy, solid
// fraction.
#pragma once

#include <cstdint>
#include <string>

namespace bench {

// Duct flow: a periodic square duct of width x width cells (walls on the four side faces) and
// `length` cells along x, dx = 1 um, water (nu = 1e-6 m^2/s), at relaxation time tau, driven by
// the pressure gradient whose exact steady peak velocity is u_lattice (lattice units). The run
// lasts `efolds` e-folding times of the slowest start-up mode (rate 2 pi^2 nu / W^2), at most
// max_steps steps; summary.json's duct_l2_error compares plane x = 0 with the exact series.
struct DuctPoint {
  double tau = 0.8;
  double u_lattice = 0.05;
  int width = 16;
  int length = 16;
  double efolds = 8;                // transient left: about exp(-efolds) of u_max
  std::int64_t max_steps = 250000;  // cap; a capped run has not reached the steady state
};
struct DuctSetup {
  std::string text;
  std::int64_t steps = 0;
  double efolds_run = 0;  // e-folding times the run lasts (< DuctPoint::efolds when capped)
  bool steady = true;     // the transient left is below exp(-DuctPoint::efolds)
};
DuctSetup duct_scene(const DuctPoint& p);

// Settling (density ratio > 1) or rising (< 1) sphere: a closed box of 6 x 6 diameters across
// and tall enough for the travel, d = diameter_cells cells, dx = 0.1 mm, water. Gravity is set so
// that Abraham's unbounded terminal speed gives particle Reynolds number re_p. The run lasts
// about 6 particle relaxation times (with the drag at re_p and the added mass); the sphere's
// peak speed (summary.json max_particle_speed) is compared with that terminal speed.
struct SpherePoint {
  double tau = 0.6;
  double density_ratio = 2;
  double re_p = 1;
  int diameter_cells = 6;
  double box_diameters = 6;  // box width / d
  double relaxation_times = 6;
};
struct SphereSetup {
  std::string text;
  double u_ref = 0;          // Abraham terminal speed, unbounded fluid [m/s]
  double u_ref_lattice = 0;  // the same in lattice units
  double dx = 0, dt = 0;
  std::int64_t steps = 0;
};
SphereSetup sphere_scene(const SpherePoint& p);

// Adhesive suspension: JKR particles (the default scene's Table 4 coal: r = 2.5 um, 1400 kg/m^3)
// in a periodic 40 x 18 x 18 um duct at dx = 1 um (walls on the y and z faces), tau = 0.65,
// driven to a peak lattice velocity u_lattice (exact duct solution without particles), gravity
// -z. Particles sit on a 7 x 3 x 3 lattice of slots (0.6-0.9 um gaps), a fixed pseudo-random
// choice of them for the requested solid fraction (at most 31.8 %), each with a pseudo-random
// initial velocity of up to initial_speed per component so that contacts form within the run.
struct SuspensionPoint {
  double surface_energy = 3e-3;  // [J/m^2]
  double solid_fraction = 0.1;
  double tau = 0.65;
  double u_lattice = 0.02;
  double initial_speed = 0.5;  // [m/s] (the peak fluid velocity is 0.4 m/s at u_lattice 0.02)
  std::int64_t steps = 4000;
};
struct SuspensionSetup {
  std::string text;
  int particles = 0;
  double solid_fraction = 0;  // what the particles placed give
};
SuspensionSetup suspension_scene(const SuspensionPoint& p);

}  // namespace bench
