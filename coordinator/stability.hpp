// The stability stress map (issue 6, part 2): the measured map (data/stability_map.csv, written
// by bench/bench_stability_map --csv and compiled into the coordinator at build time) and the
// warnings `coordinator check` and `coordinator run` print for a scene whose set-up lies near a
// point of the map that went unstable.
//
// describe() puts a scene on the map's axes (tau, peak lattice velocity, density ratio, particle
// Reynolds number, surface energy, solid fraction); the sweep's scenes (bench/stability_cases.hpp)
// are built on the same definitions, Abraham's drag below included.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "scene.hpp"

namespace coord {

// One warning per map point near the scene's set-up that went unstable (caught or missed by the
// detector) or stayed finite far from its reference (duct error above 10 %, sphere above 50 %);
// "near": on each axis the nearest map values at or below and at or above the scene's value
// (the corners of the sweep's grid cell that holds the set-up). When there is none, one line saying that the scene lies
// inside the measured stable region, or that the map does not cover it. Never empty.
std::vector<std::string> stability_warnings(const ResolvedScene& scene);

namespace stability {

// ---- the particle Reynolds number axis --------------------------------------------------------------

// Abraham (1970), paper Eq. 26: C_D = C0 (1 + delta0 / sqrt(Re))^2, C0 = 0.292386, delta0 = 9.06.
double abraham_cd(double re);
// Terminal speed [m/s] of a sphere of diameter d [m] and density ratio rho_p / rho_f in a fluid
// of kinematic viscosity nu under gravity g (magnitude, m/s^2) from Abraham's drag (unbounded fluid):
// |rho_p/rho_f - 1| g (pi/6) d^3 = C_D(Re) (pi/8) d^2 u^2, Re = u d / nu. 0 when ratio == 1 or g == 0.
double abraham_terminal_speed(double d, double density_ratio, double nu, double g);

// ---- the measured map -----------------------------------------------------------------------------

// One row of data/stability_map.csv. Columns: case, tau, u_lattice, density_ratio, re_p,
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
// data/stability_map.csv as it was when the coordinator was built ("" when it did not exist).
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
  double density_ratio = 0;   // single sphere
  double re_p = 0;            // single sphere: Abraham terminal speed x d / nu under the scene's gravity
  double surface_energy = 0;  // JKR surface_energy (0 for the non-adhesive models)
  double solid_fraction = 0;  // particle volume / fluid volume
};
SetUp describe(const ResolvedScene& scene);

}  // namespace stability
}  // namespace coord
