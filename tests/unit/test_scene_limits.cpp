// The scene's limits beyond the typed values (issue 24): derived quantities out of the range of
// double (class 1), the fluid solver's own set-up limits applied by the scene (class 2), geometry
// that overflows (class 4) and unbounded work: run length, output size, the scene file (class 5).
// Each refusal names the file, the line and the field that caused it.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <omp.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include "fluid/fluid.hpp"
#include "scene.hpp"
#include "test_helpers.hpp"

namespace {

using test_helpers::refusal;
using test_helpers::replace;

namespace fs = std::filesystem;

const char* kDuct = R"(name: "duct"
domain {
  size { x: 20e-6 y: 12e-6 z: 12e-6 }
  periodic_x: true
}
fluid {
  density: 1000
  kinematic_viscosity: 1e-6
  dx: 1e-6
  tau: 0.8
  pressure_gradient { x: 1e6 }
}
time { steps: 10 }
)";

const char* kDem = R"(domain { size { x: 1e-3 y: 1e-3 z: 1e-3 } }
time { steps: 10 dt: 1e-4 }
particles {
  normal_stiffness: 10
  particle { radius: 1e-4 density: 2500 position { x: 5e-4 y: 5e-4 z: 5e-4 } }
}
)";

// The scene on a lattice of spacing dx = 1`exponent` m ("e-170"): the same 20 x 12 x 12 cells.
std::string on_lattice(const std::string& scene, const std::string& exponent) {
  return replace(replace(scene, "dx: 1e-6", "dx: 1" + exponent), "size { x: 20e-6 y: 12e-6 z: 12e-6 }",
                 "size { x: 20" + exponent + " y: 12" + exponent + " z: 12" + exponent + " }");
}

struct Case {
  const char* what;
  std::string text;
  std::string expect;  // a part of the message: "file:line: field: ..."
};

void expect_refusals(const std::vector<Case>& cases) {
  for (const auto& c : cases) {
    const std::string msg = refusal(c.text);
    EXPECT_NE(msg.find(c.expect), std::string::npos) << c.what << ": got \"" << msg << "\"";
  }
}

// Class 1: every derived value of the domain, time and fluid sections in the range of double,
// refused naming the input that put it out of range.
TEST(SceneLimits, DerivedValuesOutOfRangeAreRefusedNamingTheirCause) {
  expect_refusals({
      // dt = (tau - 1/2) dx^2 / (3 nu): dx^2 underflows to 0, or overflows.
      {"dx underflows dt", on_lattice(kDuct, "e-170"),
       "s.pbtxt:9: fluid.dx: 1e-170 makes dt = (tau - 1/2) dx^2 / (3 nu) = 0 s, below the smallest normal double"},
      {"dx overflows dt", on_lattice(kDuct, "e160"), "s.pbtxt:9: fluid.dx: 1e+160 makes dt"},
      {"viscosity underflows dt",
       replace(on_lattice(kDuct, "e-10"), "kinematic_viscosity: 1e-6", "kinematic_viscosity: 1e308"),
       "s.pbtxt:8: fluid.kinematic_viscosity: 1e+308 makes dt"},
      {"viscosity overflows dt", replace(kDuct, "kinematic_viscosity: 1e-6", "kinematic_viscosity: 1e-323"),
       "s.pbtxt:8: fluid.kinematic_viscosity: 9.88131e-324 makes dt = (tau - 1/2) dx^2 / (3 nu) = inf s"},
      // nu dt / dx^2 given dt: overflows (tau = inf) or underflows to 0.
      {"fluid dt overflows tau", replace(kDuct, "tau: 0.8", "dt: 1e308"),
       "s.pbtxt:10: fluid.dt: 1e+308 makes the lattice viscosity nu dt / dx^2 = inf"},
      {"fluid dt underflows nu*", replace(kDuct, "tau: 0.8", "dt: 5e-324"),
       "s.pbtxt:10: fluid.dt: 4.94066e-324 makes the lattice viscosity"},
      // The velocity scale dx/dt of the output (tau = 0.5 + 3e-10 is still > 1/2 here).
      {"velocity scale",
       replace(replace(on_lattice(kDuct, "e0"), "tau: 0.8", "dt: 1e-310"), "kinematic_viscosity: 1e-6",
               "kinematic_viscosity: 1e300"),
       "s.pbtxt:10: fluid.dt: 1e-310 makes the velocity scale dx/dt = inf m/s"},
      // The dynamic viscosity rho0 nu of the flow estimate and the duct comparison.
      {"dynamic viscosity",
       replace(replace(kDuct, "density: 1000", "density: 1e300"), "kinematic_viscosity: 1e-6",
               "kinematic_viscosity: 1e10"),
       "s.pbtxt:7: fluid.density: 1e+300 makes the dynamic viscosity rho0 nu = inf Pa s"},
      // The lattice body force G dt^2 / (rho0 dx) and starting velocity u dt / dx, per component.
      {"body force underflows", replace(kDuct, "pressure_gradient { x: 1e6 }", "pressure_gradient { y: 1e-300 }"),
       "s.pbtxt:11: fluid.pressure_gradient.y: 1e-300 makes the lattice body force G dt^2 / (rho0 dx) = 1e-311, below"},
      {"initial velocity underflows", replace(kDuct, "tau: 0.8", "tau: 0.8 initial_velocity { z: 1e-307 }"),
       "s.pbtxt:10: fluid.initial_velocity.z: 1e-307 makes the lattice velocity u dt / dx"},
      // The hydrodynamic force scale rho0 dx^4 / dt^2 of a scene with particles: with tau given it
      // is rho0 (3 nu / (tau - 1/2))^2, so the viscosity is to blame, not dx.
      {"force scale",
       replace(replace(kDuct, "kinematic_viscosity: 1e-6", "kinematic_viscosity: 1e-160"), "time { steps: 10 }",
               "time { steps: 10 }\nparticles { normal_stiffness: 1e-3 particle { radius: 2.5e-6 density: 2500 "
               "position { x: 10e-6 y: 6e-6 z: 6e-6 } } }\n"),
       "s.pbtxt:8: fluid.kinematic_viscosity: 1e-160 makes the force scale rho0 dx^4 / dt^2"},
      // The time section: the DEM sub-step dt / dem_substeps and the simulated time steps x dt.
      {"DEM sub-step", replace(kDem, "dt: 1e-4", "dt: 5e-324"),
       "s.pbtxt:2: time.dt: 4.94066e-324 makes the DEM sub-step dt / dem_substeps = 0 s"},
      {"DEM sub-step subnormal", replace(kDem, "dt: 1e-4", "dt: 1e-306 dem_substeps: 1000"),
       "s.pbtxt:2: time.dt: 1e-306 makes the DEM sub-step"},
      // time.dt beside a fluid must be its step; a NaN compared false and was ignored.
      {"NaN time.dt beside a fluid", replace(kDuct, "steps: 10", "steps: 10 dt: nan"),
       "s.pbtxt:13: time.dt: conflicts with the LBM step 1e-07 s of the fluid (it is nan s)"},
      {"simulated time", replace(kDem, "steps: 10 dt: 1e-4", "steps: 1000000 dt: 1e305"),
       "s.pbtxt:2: time.dt: 1e+305 makes the simulated time steps x dt = inf s"},
  });
  // Values inside the range are untouched: the duct as before.
  const auto s = coord::parse_scene(kDuct, "d.pbtxt");
  EXPECT_NEAR(s.fluid.dt, 0.1 * 1e-12 / 1e-6, 1e-20);
}

// Class 2: what the fluid server refuses (fluid::check_setup, which make_fluid_solver applies) is
// refused by the scene, naming the scene field; and the box's upper corner is finite.
TEST(SceneLimits, TheScenesCheckAppliesTheFluidSolversLimits) {
  const int most = 4 * std::max(1, omp_get_num_procs());
  expect_refusals({
      {"threads", replace(kDuct, "tau: 0.8", "tau: 0.8 threads: 100000"),
       "s.pbtxt:10: fluid.threads: must be at most 4 per processor (" + std::to_string(most) +
           " here), got 100000 (a limit of the fluid solver)"},
      {"corner overflows (origin)",
       replace(kDem, "domain { size { x: 1e-3", "domain { origin { x: 1.7e308 } size { x: 1.5e308"),
       "s.pbtxt:1: domain.origin.x: gives the box's upper corner origin + size = inf m"},
  });
  EXPECT_NE(refusal(replace(kDem, "y: 1e-3 z: 1e-3 } }", "y: 1.7e308 z: 1e-3 } origin { y: 1e308 } }"))
                .find("s.pbtxt:1: domain.size.y: gives the box's upper corner origin + size = inf m"),
            std::string::npos);
  // A box so far from 0 that its size is lost in rounding.
  EXPECT_NE(refusal(replace(kDem, "domain { size", "domain { origin { z: 1e20 } size"))
                .find("s.pbtxt:1: domain.origin.z: is 1e+20 m, so far from 0 that the box's size 0.001 m is lost"),
            std::string::npos)
      << refusal(replace(kDem, "domain { size", "domain { origin { z: 1e20 } size"));
  // The most threads the solver takes are taken.
  EXPECT_NO_THROW(coord::parse_scene(replace(kDuct, "tau: 0.8", "tau: 0.8 threads: " + std::to_string(most)), "t"));
  // The library's check is the one make_fluid_solver applies.
  fluid::FluidSetup setup;
  setup.nx = setup.ny = setup.nz = 8;
  setup.threads = most + 1;
  const auto problem = fluid::check_setup(setup, fluid::Precision::kDouble);
  ASSERT_TRUE(problem.has_value());
  EXPECT_EQ(problem->field, fluid::SetupField::kThreads);
  try {
    fluid::make_fluid_solver(setup, fluid::Precision::kDouble);
    ADD_FAILURE() << "make_fluid_solver took " << setup.threads << " threads";
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()), problem->message());
  }
  setup.threads = 0;
  EXPECT_FALSE(fluid::check_setup(setup, fluid::Precision::kDouble).has_value());
}

std::vector<std::uint8_t> half_space(const std::array<double, 3>& point, const std::array<double, 3>& normal) {
  std::vector<std::uint8_t> solid;
  fluid::mark_solid_halfspace(solid, 12, 10, 9, point, normal);
  return solid;
}

// Class 4: a half-space normal of any finite non-zero size marks the cells of its unit vector
// ((c - point) . normal overflowed to +-inf and NaN with components near 1e308).
TEST(SceneLimits, HalfSpaceNormalsOfAnyScaleMarkTheCellsOfTheirUnitVector) {
  // No cell centre lies within 0.1 cells of the plane: round-off cannot move a cell across it.
  const std::array<double, 3> point{5.37, 4.11, 4.73}, n{1.5, -1.5, 1};
  const double length = std::sqrt(1.5 * 1.5 * 2 + 1);
  const auto unit = half_space(point, {n[0] / length, n[1] / length, n[2] / length});
  const auto count = std::count(unit.begin(), unit.end(), 1);
  EXPECT_GT(count, 100);
  EXPECT_LT(count, 12 * 10 * 9 - 100);
  std::vector<double> scales = {1e-320, 1e308 / 1.5};  // subnormal components; the largest finite
  for (int e = -300; e <= 300; e += 25) scales.push_back(std::pow(10.0, e));
  for (double scale : scales) {
    const auto scaled = half_space(point, {n[0] * scale, n[1] * scale, n[2] * scale});
    EXPECT_EQ(std::count(scaled.begin(), scaled.end(), 1), count) << "normal scaled by " << scale;
    EXPECT_TRUE(scaled == unit) << "normal scaled by " << scale;
  }
  // Through the scene: the normal (1.5e308, -1.5e308, 1e308) and its small copy.
  const std::string obstacle =
      "periodic_x: true obstacles { half_space { point { x: 8.37e-6 y: 5.11e-6 z: 7.73e-6 } normal ";
  const auto big = coord::parse_scene(
      replace(kDuct, "periodic_x: true", obstacle + "{ x: 1.5e308 y: -1.5e308 z: 1e308 } } }"), "b.pbtxt");
  const auto small =
      coord::parse_scene(replace(kDuct, "periodic_x: true", obstacle + "{ x: 1.5 y: -1.5 z: 1 } } }"), "s.pbtxt");
  ASSERT_FALSE(small.fluid.solid.empty());
  EXPECT_TRUE(big.fluid.solid == small.fluid.solid);
  // A point beyond the range of double in cells: (1e308, -1e308, 0) m lies on the plane
  // x + y + 0.3 z = 0 through the centre of a box at (-10, -6, -6) um, and marks the cells that
  // the point (0, 0, 0) marks (it overflowed to (inf, -inf) in cells: NaN, no cell solid).
  const std::string centred =
      replace(kDuct, "periodic_x: true", "periodic_x: true origin { x: -10e-6 y: -6e-6 z: -6e-6 }");
  auto plane_through = [&](const std::string& point) {
    return coord::parse_scene(replace(centred, "periodic_x: true",
                                      "periodic_x: true obstacles { half_space { point { " + point +
                                          " } normal { x: 1 y: 1 z: 0.3 } } }"),
                              "p.pbtxt")
        .fluid.solid;
  };
  const auto near = plane_through("x: 0 y: 0 z: 0"), far = plane_through("x: 1e308 y: -1e308 z: 0");
  EXPECT_GT(std::count(near.begin(), near.end(), 1), 500);
  EXPECT_TRUE(far == near);
  // Far on the fluid's side every cell is solid: refused as filling the box, as it does.
  EXPECT_NE(refusal(replace(kDuct, "periodic_x: true",
                            "periodic_x: true obstacles { half_space { point { y: 1e308 } normal { y: 1 } } }"))
                .find("s.pbtxt:4: domain.obstacles: fill the whole box"),
            std::string::npos);
  EXPECT_THROW(half_space({0, std::numeric_limits<double>::infinity(), 0}, {0, 1, 0}), std::invalid_argument);
  EXPECT_THROW(half_space(point, {0, 0, 0}), std::invalid_argument);
  EXPECT_THROW(half_space(point, {std::numeric_limits<double>::infinity(), 0, 0}), std::invalid_argument);
  const auto below = half_space({0, -1.7e308, 0}, {0.3, 1, -0.2});
  EXPECT_EQ(std::count(below.begin(), below.end(), 1), 0);
  const auto above = half_space({1.7e308, 1.7e308, 1.7e308}, {1, 1, 1});
  EXPECT_EQ(std::count(above.begin(), above.end(), 1), 12 * 10 * 9);
  // A box corner far outside the lattice bounds nothing on that side; a NaN one is refused.
  std::vector<std::uint8_t> box;
  fluid::mark_solid_box(box, 12, 10, 9, {-std::numeric_limits<double>::infinity(), 0, 0}, {3, 1e300, 1e300});
  EXPECT_EQ(std::count(box.begin(), box.end(), 1), 3 * 10 * 9);
  EXPECT_THROW(fluid::mark_solid_box(box, 12, 10, 9, {std::nan(""), 0, 0}, {3, 3, 3}), std::invalid_argument);
}

// Class 5: the run length is capped as a duration's is; the output's size is estimated (and
// warned of when large); the scene file is a regular file of at most 16 MiB, a BOM allowed.
TEST(SceneLimits, RunLengthIsCappedAsADurationIs) {
  expect_refusals({
      {"INT64_MAX steps", replace(kDuct, "steps: 10", "steps: 9223372036854775807"),
       "s.pbtxt:13: time.steps: is 9223372036854775807 steps; too many (at most 1e12)"},
      {"just beyond", replace(kDuct, "steps: 10", "steps: 1000000000001"), "s.pbtxt:13: time.steps: is 1000000000001"},
  });
  EXPECT_EQ(coord::parse_scene(replace(kDuct, "steps: 10", "steps: 1000000000000"), "d").steps, 1000000000000);
}

TEST(SceneLimits, OutputSizeIsEstimatedAndWarnedOfWhenLarge) {
  // 20 x 12 x 12 cells, fields every 100 of 1000 steps and the initial frame: 11 frames of 40 B a
  // cell; reports every 10 steps: 100 rows.
  const auto s = coord::parse_scene(
      replace(kDuct, "steps: 10 }", "steps: 1000 }\noutput { field_interval: 100 report_interval: 10 }"), "d");
  const coord::OutputEstimate e = coord::estimate_output(s);
  EXPECT_EQ(e.field_frames, 11);
  EXPECT_EQ(e.particle_frames, 0);
  EXPECT_EQ(e.series_rows, 100);
  EXPECT_GE(e.field_frame_bytes, 20 * 12 * 12 * 40.0);
  EXPECT_LT(e.field_frame_bytes, 20 * 12 * 12 * 40.0 + 16e3);
  EXPECT_GE(e.bytes, 11 * e.field_frame_bytes + e.series_bytes);
  EXPECT_EQ(coord::output_bytes_estimate(s), e.bytes);
  for (const auto& w : s.warnings) EXPECT_EQ(w.find("GB to --out"), std::string::npos) << w;
  // Every step for 1e6 steps: 1e6 frames of 0.1177 MB, 117.7 GB.
  const auto big =
      coord::parse_scene(replace(kDuct, "steps: 10 }", "steps: 1000000 }\noutput { field_interval: 1 }"), "big.pbtxt");
  EXPECT_GT(coord::output_bytes_estimate(big), 115e9);
  EXPECT_LT(coord::output_bytes_estimate(big), 125e9);
  EXPECT_TRUE(std::any_of(big.warnings.begin(), big.warnings.end(), [](const std::string& w) {
    return w.find("the run will write about 117.7 GB to --out") != std::string::npos &&
           w.find("1000001 field frames") != std::string::npos;
  }));
  // Particle frames at steps 0, 5 and 10 of 160 B a particle; rows at 4, 8 and the last step.
  const auto p = coord::parse_scene(std::string(kDem) + "output { particle_interval: 5 report_interval: 4 }\n", "p");
  const coord::OutputEstimate pe = coord::estimate_output(p);
  EXPECT_EQ(pe.field_frames, 0);
  EXPECT_EQ(pe.particle_frames, 3);
  EXPECT_EQ(pe.series_rows, 3);
  EXPECT_GE(pe.particle_frame_bytes, 160.0);
  EXPECT_LT(pe.particle_frame_bytes, 160.0 + 16e3);
  // Without the initial frame.
  const auto q = coord::parse_scene(std::string(kDem) + "output { particle_interval: 5 write_initial: false }\n", "q");
  EXPECT_EQ(coord::estimate_output(q).particle_frames, 2);
}

std::string load_refusal(const std::string& path) {
  try {
    coord::load_scene_file(path);
  } catch (const coord::InputError& e) {
    return e.what();
  }
  return "accepted";
}

TEST(SceneLimits, SceneFileIsARegularFileOfAtMost16MiB) {
  const fs::path dir = fs::temp_directory_path() / ("lbmdem_scene_limits_" + std::to_string(getpid()));
  fs::create_directories(dir);
  EXPECT_NE(load_refusal(dir.string()).find(dir.string() + ": is a directory, not a scene file"), std::string::npos)
      << load_refusal(dir.string());
  EXPECT_NE(load_refusal("/dev/zero").find("/dev/zero: is not a regular file"), std::string::npos)
      << load_refusal("/dev/zero");
  // A file of 17 MiB (sparse: nothing is written) is refused before it is read.
  const fs::path large = dir / "large.pbtxt";
  { std::ofstream(large) << kDuct; }
  fs::resize_file(large, std::uintmax_t(17) << 20);
  EXPECT_NE(load_refusal(large.string()).find(large.string() + ": is larger than 16 MiB"), std::string::npos)
      << load_refusal(large.string());
  // A pipe is read up to the limit.
  const fs::path fifo = dir / "fifo.pbtxt";
  ASSERT_EQ(mkfifo(fifo.c_str(), 0600), 0);
  const pid_t writer = fork();
  if (writer == 0) {
    const int fd = open(fifo.c_str(), O_WRONLY);
    const std::string chunk(1 << 20, ' ');
    for (int i = 0; i < 17 && fd >= 0; ++i)
      if (write(fd, chunk.data(), chunk.size()) < 0) break;
    _exit(0);
  }
  EXPECT_NE(load_refusal(fifo.string()).find("is larger than 16 MiB"), std::string::npos);
  int status = 0;
  waitpid(writer, &status, 0);
  // A UTF-8 byte-order mark in front of a valid scene is no part of it.
  const fs::path bom = dir / "bom.pbtxt";
  { std::ofstream(bom, std::ios::binary) << "\xEF\xBB\xBF" << kDuct; }
  const auto s = coord::load_scene_file(bom.string());
  EXPECT_EQ(s.name, "duct");
  EXPECT_EQ(s.text, kDuct);
  // Line numbers are those of the file.
  { std::ofstream(bom, std::ios::binary) << "\xEF\xBB\xBF" << replace(kDuct, "tau: 0.8", "tau: 0.4"); }
  EXPECT_NE(load_refusal(bom.string()).find(bom.string() + ":10: fluid.tau"), std::string::npos)
      << load_refusal(bom.string());
  fs::remove_all(dir);
}

}  // namespace
