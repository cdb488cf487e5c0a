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

namespace {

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

std::string refusal(const std::string& text) {
  try {
    coord::parse_scene(text, "s.pbtxt");
  } catch (const coord::InputError& e) {
    return e.what();
  }
  return "accepted";
}

std::string replace(std::string s, const std::string& from, const std::string& to) {
  const auto at = s.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  if (at != std::string::npos) s.replace(at, from.size(), to);
  return s;
}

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

}  // namespace
