// Scene parsing, validation and unit conversion: values against physics.md section 1 and the
// paper's Table 4; every refusal names the file, the line and the field.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "coupling.pb.h"
#include "dem/contact_params.hpp"
#include "scene.hpp"
#include "scene.pb.h"
#include "test_helpers.hpp"

namespace {

using test_helpers::kDem;
using test_helpers::refusal;
using test_helpers::replace;

const char* kDuct = R"(name: "duct"
domain {
  size { x: 100e-6 y: 30e-6 z: 30e-6 }
  periodic_x: true
}
fluid {
  density: 1000
  kinematic_viscosity: 1e-6
  dx: 1e-6
  tau: 0.65
  pressure_gradient { x: 1e7 }
}
time { steps: 10 }
)";

TEST(Scene, DerivesLatticeParametersOfTable4) {
  const auto s = coord::parse_scene(kDuct, "duct.pbtxt");
  ASSERT_TRUE(s.has_fluid);
  EXPECT_FALSE(s.has_particles);
  // Table 4: dx = 1 um, tau = 0.65, nu = 1e-6 -> nu* = 0.05, dt = 5e-8 s (exact to round-off).
  EXPECT_NEAR(s.fluid.dt, 5e-8, 1e-20);
  EXPECT_NEAR(s.fluid.nu_lattice, 0.05, 1e-15);
  EXPECT_EQ(s.fluid.nx, 100);
  EXPECT_EQ(s.fluid.ny, 30);
  EXPECT_EQ(s.fluid.nz, 30);
  // G* = G dt^2 / (rho0 dx) (kg m^-2 s^-2 -> a = 1, b = -2, c = -2).
  EXPECT_NEAR(s.fluid.body_force[0], 1e7 * 25e-16 / (1000 * 1e-6), 1e-18);
  // Square duct of width W: u_max = 0.0736714 G W^2 / mu (physics.md section 2, 6 digits).
  EXPECT_NEAR(s.fluid.expected_max_velocity, 0.0736714 * 1e7 * 9e-10 / 1e-3, 1e-6 * 0.66);
  EXPECT_EQ(s.steps, 10);
  EXPECT_EQ(s.dem_substeps, 100);
  EXPECT_EQ(s.field_interval, 10);  // default: last step only
}

TEST(Scene, DtGivenDirectlyGivesTau) {
  const auto s = coord::parse_scene(replace(kDuct, "tau: 0.65", "dt: 5e-8"), "d.pbtxt");
  EXPECT_NEAR(s.fluid.tau, 0.65, 1e-12);
}

TEST(Scene, DurationRoundsUpToWholeSteps) {
  const auto s = coord::parse_scene(replace(kDuct, "steps: 10", "duration: 1.01e-6"), "d.pbtxt");
  EXPECT_EQ(s.steps, 21);  // 1.01e-6 / 5e-8 = 20.2 -> 21
}

TEST(Scene, DurationShorterThanAStepRunsOneStep) {
  const auto s = coord::parse_scene(replace(kDuct, "steps: 10", "duration: 1e-20"), "d.pbtxt");
  EXPECT_EQ(s.steps, 1);  // "rounded up to whole steps" (scene.proto): never none
}

TEST(Scene, MemoryEstimateCountsOnePopulationSet) {
  // The in-place AA pattern keeps one set of 19 populations, plus about 2 B per cell of solid
  // flags and boundary tables (make_fluid_solver's own check).
  const auto s = coord::parse_scene(kDuct, "d.pbtxt");
  EXPECT_DOUBLE_EQ(coord::fluid_memory_estimate(s.fluid), 100.0 * 30 * 30 * (19 * 8 + 2));
  const auto f = coord::parse_scene(replace(kDuct, "tau: 0.65", "tau: 0.65 precision: FLOAT"), "d.pbtxt");
  EXPECT_DOUBLE_EQ(coord::fluid_memory_estimate(f.fluid), 100.0 * 30 * 30 * (19 * 4 + 2));
}

TEST(Scene, ForceAlongAWalledAxisDrivesNoThroughFlow) {
  // x periodic, the force along y (walled): the walls hold it, no duct or channel flow to estimate.
  const auto s =
      coord::parse_scene(replace(kDuct, "pressure_gradient { x: 1e7 }", "pressure_gradient { y: 1e7 }"), "d.pbtxt");
  EXPECT_EQ(s.fluid.expected_max_velocity, 0.0);
  EXPECT_NE(s.fluid.flow_estimate.find("no through-flow"), std::string::npos) << s.fluid.flow_estimate;
  for (const auto& w : s.warnings) EXPECT_EQ(w.find("accelerates without bound"), std::string::npos) << w;
  // Held by the walls: rho spans 3 |G*| (ny - 1), +-1.5 |G*| (ny - 1) about rho0 at rest.
  // G* = G dt^2 / (rho0 dx) = 2.5e-4 here (G = 1e8 Pa/m): +-0.010875, a warning (the refusal is
  // in RefusesBadInputNamingFileLineAndField).
  const auto held =
      coord::parse_scene(replace(kDuct, "pressure_gradient { x: 1e7 }", "pressure_gradient { y: 1e8 }"), "d.pbtxt");
  EXPECT_TRUE(std::any_of(held.warnings.begin(), held.warnings.end(), [](const std::string& w) {
    return w.find("hydrostatic density gradient of +-0.010875") != std::string::npos;
  }));
  // The same force with y periodic too: a plane channel between the z walls, as before.
  const auto p =
      coord::parse_scene(replace(replace(kDuct, "pressure_gradient { x: 1e7 }", "pressure_gradient { y: 1e7 }"),
                                 "periodic_x: true", "periodic_x: true periodic_y: true"),
                         "d.pbtxt");
  EXPECT_NEAR(p.fluid.expected_max_velocity, 1e7 * 30e-6 * 30e-6 / (8 * 1e-3), 1e-12);
}

TEST(Scene, DemOnlySceneBuildsWallsAndSubstep) {
  const auto s = coord::parse_scene(kDem, "dem.pbtxt");
  EXPECT_FALSE(s.has_fluid);
  EXPECT_TRUE(s.has_particles);
  EXPECT_EQ(s.dem.walls_size(), 6);  // every face of a closed box
  EXPECT_DOUBLE_EQ(s.dem.substep(), 1e-6);
  EXPECT_EQ(s.dem.particles().id_size(), 2);
  EXPECT_EQ(s.dem.particles().id(1), 1);  // default id: the index
}

struct Bad {
  const char* what;
  std::string text;
  std::string expect;  // substring of the message: "file:line: field"
};

TEST(Scene, RefusesBadInputNamingFileLineAndField) {
  const std::vector<Bad> cases = {
      {"syntax", replace(kDuct, "periodic_x: true", "periodic_x: true }}"), "s.pbtxt:4:"},
      {"unknown field", replace(kDuct, "periodic_x: true", "periodic_w: true"), "s.pbtxt:4:"},
      {"wrong type", replace(kDuct, "tau: 0.65", "tau: \"fast\""), "s.pbtxt:10:"},
      {"tau <= 1/2", replace(kDuct, "tau: 0.65", "tau: 0.5"), "s.pbtxt:10: fluid.tau: must be > 1/2"},
      {"negative viscosity", replace(kDuct, "kinematic_viscosity: 1e-6", "kinematic_viscosity: -1e-6"),
       "s.pbtxt:8: fluid.kinematic_viscosity: must be > 0"},
      {"missing density", replace(kDuct, "density: 1000", ""), "fluid.density: missing"},
      {"size not whole cells", replace(kDuct, "x: 100e-6 y", "x: 100.5e-6 y"), "s.pbtxt:3: domain.size.x"},
      {"too fast", replace(kDuct, "x: 1e7", "x: 1e8"), "s.pbtxt:11: fluid.pressure_gradient"},
      {"zero steps", replace(kDuct, "steps: 10", "steps: 0"), "s.pbtxt:13: time.steps"},
      {"no time", replace(kDuct, "time { steps: 10 }", ""), "time: missing"},
      {"zero output interval", std::string(kDuct) + "output { field_interval: 0 }\n",
       "s.pbtxt:14: output.field_interval: must be >= 1"},
      {"huge domain", replace(kDuct, "x: 100e-6 y: 30e-6 z: 30e-6", "x: 0.01 y: 0.01 z: 0.01"), "domain.size: needs"},
      {"particle outside", replace(kDem, "x: 2e-4 y: 5e-4", "x: 2e-3 y: 5e-4"),
       "s.pbtxt:7: particles.particle[1].position: lies outside"},
      {"particle cuts wall", replace(kDem, "x: 2e-4 y: 5e-4", "x: 0.5e-4 y: 5e-4"), "cuts the wall"},
      {"overlap", replace(kDem, "x: 2e-4 y: 5e-4", "x: 4e-4 y: 5e-4"),
       "s.pbtxt:7: particles.particle[1].position: overlaps particle[0]"},
      {"zero radius",
       replace(kDem, "radius: 1e-4 density: 2500 position { x: 2e-4", "radius: 0 density: 2500 position { x: 2e-4"),
       "particles.particle[1].radius: must be > 0"},
      {"DEM step too large", replace(kDem, "normal_stiffness: 10", "normal_stiffness: 1e9"),
       "s.pbtxt:5: particles.normal_stiffness: the DEM step"},
      {"restitution", replace(kDem, "normal_stiffness: 10", "normal_stiffness: 10 restitution: 1.5"),
       "particles.restitution: must be in (0, 1]"},
      {"no dt without fluid", replace(kDem, " dt: 1e-4", ""), "time.dt: missing"},
      {"nothing to do", "domain { size { x: 1 y: 1 z: 1 } }\ntime { steps: 1 dt: 1 }\n", "nothing to simulate"},
      // Starting speeds the first stability check would stop at (dx/dt = 20 m/s here: 10 m/s is
      // 0.5 in lattice units, above the default limit 0.4; the particle limit is 0.5 dx/dt).
      {"fluid starts too fast", replace(kDuct, "tau: 0.65", "tau: 0.65 initial_velocity { x: 10 }"),
       "s.pbtxt:10: fluid.initial_velocity: is 0.5 in lattice units"},
      {"particle starts too fast",
       std::string(kDuct) + "particles { normal_stiffness: 1e-3 particle { radius: 2.5e-6 density: 2500 "
                            "position { x: 50e-6 y: 15e-6 z: 15e-6 } velocity { x: 11 } } }\n",
       "s.pbtxt:14: particles.particle[0].velocity: is 11 m/s, above the stability limit max_particle_speed = 10"},
      // A force along the walled y axis: G* = 0.025 at 1e10 Pa/m, +-1.0875 at rest, and the first
      // sound waves swing to twice that, past the density limit 0.5 (test_scene's warning case).
      {"force held by walls", replace(kDuct, "pressure_gradient { x: 1e7 }", "pressure_gradient { y: 1e10 }"),
       "s.pbtxt:11: fluid.pressure_gradient: along the walled y axis is held by a hydrostatic density gradient "
       "of +-1.0875"},
      // Enum numbers without a name (text format takes numbers; proto3 keeps unknown ones).
      {"precision number", replace(kDuct, "tau: 0.65", "tau: 0.65 precision: 7"),
       "s.pbtxt:10: fluid.precision: has no value 7"},
      {"solid fraction number", replace(kDuct, "tau: 0.65", "tau: 0.65 solid_fraction: 9"),
       "s.pbtxt:10: fluid.solid_fraction: has no value 9"},
      {"contact model number", replace(kDem, "normal_stiffness: 10", "normal_stiffness: 10 contact_model: 5"),
       "s.pbtxt:5: particles.contact_model: has no value 5"},
      {"kind number", replace(kDem, "z: 5e-4 } }\n}", "z: 5e-4 } kind: 4 }\n}"),
       "s.pbtxt:7: particles.particle[1].kind: has no value 4"},
      // Fields the chosen contact model does not use.
      {"tangential stiffness with JKR",
       replace(kDem, "normal_stiffness: 10", "contact_model: JKR youngs_modulus: 1e7 tangential_stiffness: 5"),
       "s.pbtxt:5: particles.tangential_stiffness: is for the linear model"},
      {"poisson ratio with linear", replace(kDem, "normal_stiffness: 10", "normal_stiffness: 10 poisson_ratio: 0.3"),
       "s.pbtxt:5: particles.poisson_ratio: is not used by the linear contact model"},
      // Non-finite values.
      {"infinite wall surface energy",
       replace(kDem, "normal_stiffness: 10", "contact_model: JKR youngs_modulus: 1e7 wall_surface_energy: inf"),
       "s.pbtxt:5: particles.wall_surface_energy: must be >= 0"},
      {"NaN half-space point",
       replace(kDuct, "periodic_x: true",
               "periodic_x: true obstacles { half_space { point { x: nan } normal { z: 1 } } }"),
       "s.pbtxt:4: domain.obstacles[0].half_space.point: must be finite"},
      {"infinite box corner",
       replace(kDuct, "periodic_x: true",
               "periodic_x: true obstacles { box { lo { x: -inf } hi { x: 1e-5 y: 1e-5 z: 1e-5 } } }"),
       "s.pbtxt:4: domain.obstacles[0].box.lo: must be finite"},
      {"NaN particle wall point",
       replace(kDem, "normal_stiffness: 10", "normal_stiffness: 10 wall { point { z: nan } normal { z: 1 } }"),
       "s.pbtxt:5: particles.wall[0].point: must be finite"},
      {"timeout below a millisecond", replace(kDuct, "steps: 10", "steps: 10 server_timeout: 1e-4"),
       "s.pbtxt:13: time.server_timeout: must be in [0.001, 1e+06] s"},
      {"timeout beyond 1e6 s", replace(kDuct, "steps: 10", "steps: 10 server_timeout: 1e16"),
       "s.pbtxt:13: time.server_timeout: must be in [0.001, 1e+06] s"},
  };
  for (const auto& c : cases) {
    const std::string msg = refusal(c.text);
    EXPECT_NE(msg.find(c.expect), std::string::npos) << c.what << ": got \"" << msg << "\"";
  }
}

TEST(Scene, ParticlesSmallerThanFourCellsAreRefusedWithAFluid) {
  const std::string text = std::string(kDuct) +
                           "particles { normal_stiffness: 1e-3 particle { radius: 1.5e-6 density: 2500 "
                           "position { x: 50e-6 y: 15e-6 z: 15e-6 } } }\n";
  EXPECT_NE(refusal(text).find("particles.particle[0].radius: the particle is 3 cells across"), std::string::npos)
      << refusal(text);
}

// The scene reads the contact parameters by the names of their declaration
// (dem/contact_params.hpp) and sends them under the same names; every scene model is a DEM model.
TEST(Scene, ContactParametersAreFieldsOfTheSceneAndTheSetup) {
  namespace gp = google::protobuf;
  for (const dem::ContactParamInfo& p : dem::kContactParams) {
    const gp::FieldDescriptor* in = lbmdem::scene::Particles::descriptor()->FindFieldByName(std::string(p.name));
    ASSERT_NE(in, nullptr) << p.name;
    EXPECT_EQ(in->cpp_type(), gp::FieldDescriptor::CPPTYPE_DOUBLE) << p.name;
    EXPECT_TRUE(in->has_presence()) << p.name;
    if (!p.member) continue;
    const gp::FieldDescriptor* out = lbmdem::coupling::DemSetup::descriptor()->FindFieldByName(std::string(p.name));
    ASSERT_NE(out, nullptr) << p.name;
    EXPECT_EQ(out->cpp_type(), gp::FieldDescriptor::CPPTYPE_DOUBLE) << p.name;
  }
  const gp::EnumDescriptor* models = lbmdem::scene::Particles::ContactModel_descriptor();
  for (int i = 0; i < models->value_count(); ++i) {
    const auto model = lbmdem::scene::Particles::ContactModel(models->value(i)->number());
    std::string text(kDem);
    const std::string params =
        model == lbmdem::scene::Particles::HERTZ_MINDLIN || model == lbmdem::scene::Particles::JKR
            ? "youngs_modulus: 1e4"
            : "normal_stiffness: 10";
    text.replace(text.find("normal_stiffness: 10"), 20, "contact_model: " + models->value(i)->name() + " " + params);
    const auto s = coord::parse_scene(text, "s.pbtxt");
    EXPECT_NE(std::find(dem::kContactModelNames.begin(), dem::kContactModelNames.end(), s.dem.contact_model()),
              dem::kContactModelNames.end())
        << models->value(i)->name() << " -> " << s.dem.contact_model();
  }
}

TEST(Scene, DefaultSceneIsValid) {
  const auto s = coord::parse_scene(coord::embedded_default_scene(), "<embedded default>");
  EXPECT_TRUE(s.has_fluid);
  EXPECT_GT(s.steps, 0);
}

TEST(Scene, ShippedScenesAreValid) {
  for (const char* f : {"scenes/default.pbtxt", "scenes/validation/duct_dx1.pbtxt", "scenes/validation/duct_dx2.pbtxt"})
    EXPECT_NO_THROW(coord::load_scene_file(std::string(LBMDEM_SOURCE_DIR) + "/" + f)) << f;
}

}  // namespace
