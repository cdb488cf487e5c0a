// The stability stress map (issue 6, part 2): the measured map (data/stability_map.csv, written
// by bench/bench_stability_map --csv and compiled into the coordinator at build time) and the
// lines `coordinator check` and `coordinator run` print about it: a warning for a scene whose
// set-up lies near a point of the map that went unstable, a note otherwise.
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

// One line of the comparison with the map. A warning is something the user should change: the
// set-up lies near a map point that went wrong. A note only informs: the set-up lies inside the
// measured stable region, the map does not cover it, or no map was compiled in.
struct MapLine {
  enum class Kind { kNote, kWarning };
  Kind kind = Kind::kNote;
  std::string text;  // "stability map: ..."
  bool warning() const { return kind == Kind::kWarning; }
  // "warning: " or "note: ", the prefix the coordinator prints the line with.
  const char* prefix() const { return warning() ? "warning: " : "note: "; }
};

// One warning per map point near the scene's set-up that went unstable (caught or missed by the
// detector) or stayed finite far from its reference (duct error above 10 %, sphere above 50 %);
// "near": on each axis the nearest map values at or below and at or above the scene's value
// (the corners of the sweep's grid cell that holds the set-up). Then notes: one saying that the
// scene lies inside the measured stable region (of the cases with no such point), one that the map
// does not cover it (of the cases outside the map), or that no map was compiled in. Never empty.
std::vector<MapLine> stability_map_lines(const ResolvedScene& scene);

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

// stability_map_lines() against a given map (the tests use their own).
std::vector<MapLine> map_lines_against(const ResolvedScene& scene, const std::vector<MapRow>& map);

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
