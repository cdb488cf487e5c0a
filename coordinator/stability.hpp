// The stability stress map (issue 6, part 2): the three sweep cases' scenes, the measured map
// (bench/stability_map.csv, written by bench/bench_stability_map and compiled into the
// coordinator at build time) and the warnings `coordinator check` and `coordinator run` print
// for a scene whose set-up lies near a point of the map that went unstable.
//
// The scene builders live here, next to the warnings, so that the map's axes (tau, peak lattice
// velocity, density ratio, particle Reynolds number, surface energy, solid fraction) mean the
// same thing when the map is measured and when a scene is compared with it.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "scene.hpp"

namespace coord {

// One warning per map point near the scene's set-up that went unstable (caught or missed by the
// detector) or stayed finite far from its reference (duct error above 10 %, sphere above 50 %);
// "near": on each axis the nearest map values at or below and at or above the scene's value
// (the corners of the sweep's grid cell that holds the set-up). When there is none, one line saying that the scene lies inside the measured stable
// region, or that the map does not cover it. Never empty.
std::vector<std::string> stability_warnings(const ResolvedScene& scene);

namespace stability {

// ---- the sweep cases ----------------------------------------------------------------------------

// Abraham (1970), paper Eq. 26: C_D = C0 (1 + delta0 / sqrt(Re))^2, C0 = 0.292386, delta0 = 9.06.
double abraham_cd(double re);
// Terminal speed [m/s] of a sphere of diameter d [m] and density ratio rho_p / rho_f in a fluid
// of kinematic viscosity nu under gravity g (magnitude, m/s^2) from Abraham's drag (unbounded fluid):
// |rho_p/rho_f - 1| g (pi/6) d^3 = C_D(Re) (pi/8) d^2 u^2, Re = u d / nu. 0 when ratio == 1 or g == 0.
double abraham_terminal_speed(double d, double density_ratio, double nu, double g);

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

// ---- the measured map -----------------------------------------------------------------------------

// One row of bench/stability_map.csv. Columns: case, tau, u_lattice, density_ratio, re_p,
// surface_energy, solid_fraction, status, exit_code, error, caught, message. Empty numbers are NaN.
struct MapRow {
  std::string kind;  // "duct", "sphere", "suspension"
  double tau = 0, u_lattice = 0, density_ratio = 0, re_p = 0, surface_energy = 0, solid_fraction = 0;
  std::string status;  // "stable", "unstable", "missed", "refused", "not_steady"
  int exit_code = 0;
  double error = 0;
  std::string caught;  // "caught", "missed", "n/a"
  std::string message;
  bool unstable() const { return status == "unstable" || status == "missed"; }
};

std::string csv_header();
std::string csv_line(const MapRow& r);
std::vector<MapRow> parse_map_csv(const std::string& text);
// bench/stability_map.csv as it was when the coordinator was built ("" when it did not exist).
const std::string& embedded_map_csv();

// stability_warnings() against a given map (the tests use their own).
std::vector<std::string> warnings_against(const ResolvedScene& scene, const std::vector<MapRow>& map);

// What the map compares: the scene's set-up on the map's axes.
struct SetUp {
  bool fluid = false;
  double tau = 0;
  double u_lattice = 0;  // expected peak lattice velocity (scene.cpp: exact channel/duct solution); 0 unknown
  std::string u_estimate;
  int particles = 0;
  double density_ratio = 0;  // single sphere
  double re_p = 0;           // single sphere: Abraham terminal speed x d / nu under the scene's gravity
  double surface_energy = 0; // JKR surface_energy (0 for the non-adhesive models)
  double solid_fraction = 0; // particle volume / fluid volume
};
SetUp describe(const ResolvedScene& scene);

}  // namespace stability
}  // namespace coord
