// stability_map_lines(): a scene's set-up against the measured stability map (coordinator/stability.hpp).
// Part against a small map written here (independent of the measurement), part against the map
// compiled in from data/stability_map.csv; how `coordinator check` prints the lines.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <string>
#include <utility>

#include "scene.hpp"
#include "stability.hpp"
#include "stability_cases.hpp"
#include "run_command.hpp"

namespace {

using test_helpers::run_command;

namespace st = coord::stability;

using Lines = std::vector<coord::MapLine>;

bool any_contains(const Lines& v, const std::string& what) {
  return std::any_of(v.begin(), v.end(),
                     [&](const coord::MapLine& l) { return l.text.find(what) != std::string::npos; });
}

std::string join(const Lines& v) {
  std::string s;
  for (const auto& x : v) s += x.prefix() + x.text + "\n";
  return s;
}

long warnings(const Lines& v) {
  return std::count_if(v.begin(), v.end(), [](const coord::MapLine& l) { return l.warning(); });
}

coord::ResolvedScene duct(double tau, double u) {
  bench::DuctPoint p;
  p.tau = tau;
  p.u_lattice = u;
  return coord::parse_scene(bench::duct_scene(p).text, "duct");
}

const char* kMap =
    "case,tau,u_lattice,density_ratio,re_p,surface_energy,solid_fraction,status,exit_code,error,caught,message\n"
    "duct,0.5005,0.1,,,,,missed,0,2.5,missed,\"finished (exit 0) but duct L2 error 2.5\"\n"
    "duct,0.5005,0.25,,,,,unstable,4,,caught,\"fluid became unstable at step 5: lattice speed 3, \"\"tau\"\"\"\n"
    "duct,0.6,0.1,,,,,stable,0,0.006,n/a,ok\n"
    "duct,0.6,0.25,,,,,stable,0,0.006,n/a,\"ok\"\n"
    "duct,0.8,0.1,,,,,stable,0,0.004,n/a,ok\n"
    "duct,0.8,0.25,,,,,stable,0,0.004,n/a,ok\n";

TEST(StabilityMap, CsvRoundTrip) {
  const auto rows = st::parse_map_csv(kMap);
  ASSERT_EQ(rows.size(), 6u);
  EXPECT_EQ(rows[1].status, "unstable");
  EXPECT_EQ(rows[1].exit_code, 4);
  EXPECT_EQ(rows[1].message, "fluid became unstable at step 5: lattice speed 3, \"tau\"");
  EXPECT_TRUE(std::isnan(rows[1].density_ratio));
  const auto again = st::parse_map_csv(st::csv_header() + "\n" + st::csv_line(rows[1]) + "\n");
  ASSERT_EQ(again.size(), 1u);
  EXPECT_EQ(again[0].message, rows[1].message);
  EXPECT_DOUBLE_EQ(again[0].tau, 0.5005);
}

TEST(StabilityMap, WarnsNearUnstableAndMissedPoints) {
  const auto map = st::parse_map_csv(kMap);
  // On the unstable grid point itself: one warning, naming the point and the outcome.
  auto w = st::map_lines_against(duct(0.5005, 0.25), map);
  EXPECT_TRUE(any_contains(w, "duct flow at tau 0.5005, peak lattice velocity 0.25 went unstable (exit 4, caught)"))
      << join(w);
  EXPECT_FALSE(any_contains(w, "inside the measured stable region")) << join(w);
  ASSERT_EQ(w.size(), 1u) << join(w);
  EXPECT_TRUE(w[0].warning()) << join(w);
  EXPECT_STREQ(w[0].prefix(), "warning: ");
  // Between the grid lines: every corner that went wrong is named, the missed one too.
  w = st::map_lines_against(duct(0.55, 0.2), map);
  EXPECT_TRUE(any_contains(w, "tau 0.5005, peak lattice velocity 0.25 went unstable")) << join(w);
  EXPECT_TRUE(any_contains(w,
                           "tau 0.5005, peak lattice velocity 0.1 finished (exit 0) with output the instability "
                           "detector did not flag"))
      << join(w);
  EXPECT_EQ(std::count_if(w.begin(), w.end(), [](auto& l) { return l.text.find("stability map: the ") == 0; }), 2)
      << join(w);
  EXPECT_EQ(warnings(w), 2) << join(w);
}

// Inside the stable region, outside the map, or without a map: nothing to change, so a note,
// never a warning.
TEST(StabilityMap, SaysInsideOrNotCoveredAsANote) {
  const auto map = st::parse_map_csv(kMap);
  auto w = st::map_lines_against(duct(0.7, 0.15), map);
  ASSERT_EQ(w.size(), 1u) << join(w);
  EXPECT_NE(w[0].text.find("inside the measured stable region"), std::string::npos) << w[0].text;
  EXPECT_NE(w[0].text.find("4 neighbouring map points stable"), std::string::npos) << w[0].text;
  EXPECT_FALSE(w[0].warning()) << join(w);
  EXPECT_STREQ(w[0].prefix(), "note: ");
  w = st::map_lines_against(duct(1.5, 0.15), map);  // tau beyond the map's 0.8
  ASSERT_EQ(w.size(), 1u) << join(w);
  EXPECT_NE(w[0].text.find("does not cover"), std::string::npos) << w[0].text;
  EXPECT_NE(w[0].text.find("tau 1.5 outside the map's 0.5005 .. 0.8"), std::string::npos) << w[0].text;
  EXPECT_FALSE(w[0].warning()) << join(w);
  w = st::map_lines_against(duct(0.7, 0.15), {});
  ASSERT_EQ(w.size(), 1u);
  EXPECT_NE(w[0].text.find("no measured map"), std::string::npos);
  EXPECT_FALSE(w[0].warning()) << join(w);
}

TEST(StabilityMap, SceneOnTheMapsAxes) {
  // The default scene: 30 JKR particles, 3 mJ/m^2, phi = 30 x 65.4 um^3 / 72000 um^3 = 2.7 %.
  const auto def = coord::parse_scene(coord::embedded_default_scene(), "<embedded default>");
  const auto u = st::describe(def);
  EXPECT_DOUBLE_EQ(u.tau, 0.65);
  EXPECT_NEAR(u.u_lattice, 0.0166, 0.0005);  // README: peak 0.33 m/s, lattice 0.017
  EXPECT_EQ(u.particles, 30);
  EXPECT_DOUBLE_EQ(u.surface_energy, 3e-3);
  EXPECT_NEAR(u.solid_fraction, 0.0273, 0.0005);
  // A sphere of the map: the Reynolds number from Abraham's terminal speed is the one it was built for.
  bench::SpherePoint p;
  p.tau = 0.6;
  p.density_ratio = 2;
  p.re_p = 1;
  const auto s = st::describe(coord::parse_scene(bench::sphere_scene(p).text, "sphere"));
  EXPECT_EQ(s.particles, 1);
  EXPECT_DOUBLE_EQ(s.density_ratio, 2);
  EXPECT_NEAR(s.re_p, 1, 1e-9);
}

// Against the map compiled in (data/stability_map.csv as measured).
TEST(StabilityMap, EmbeddedMap) {
  const auto map = st::parse_map_csv(st::embedded_map_csv());
  if (map.empty()) GTEST_SKIP() << "data/stability_map.csv was not there at build time";
  // tau 0.5005 at a peak lattice velocity of 0.25 blew up in the measured map.
  auto w = coord::stability_map_lines(duct(0.5005, 0.25));
  EXPECT_TRUE(any_contains(w, "went unstable")) << join(w);
  EXPECT_GE(warnings(w), 1) << join(w);
  // The default scene lies inside the measured stable region, and says so in a note.
  w = coord::stability_map_lines(coord::parse_scene(coord::embedded_default_scene(), "<embedded default>"));
  ASSERT_EQ(w.size(), 1u) << join(w);
  EXPECT_NE(w[0].text.find("inside the measured stable region"), std::string::npos) << w[0].text;
  EXPECT_FALSE(w[0].warning()) << join(w);
}

// What the user sees: `coordinator check` of the default scene (inside the measured stable
// region) prints the map's line as a note, and no warning at all.
TEST(StabilityMap, CheckPrintsTheStableRegionAsANoteNotAWarning) {
  if (st::parse_map_csv(st::embedded_map_csv()).empty())
    GTEST_SKIP() << "data/stability_map.csv was not there at build time";
  const auto [output, status] = run_command(std::string(LBMDEM_BINARY_DIR) + "/coordinator check");
  ASSERT_EQ(status, 0) << output;
  EXPECT_NE(output.find("\nnote: stability map: inside the measured stable region"), std::string::npos) << output;
  EXPECT_EQ(output.find("warning: stability map"), std::string::npos) << output;
  EXPECT_NE(output.find("warnings: none"), std::string::npos) << output;
}

}  // namespace
