// A swapped-in DEM process on both coupling paths: the Python DEM server
// (examples/python_dem/dem_server.py, started with --dem-command) coupled to fluid_server through
// the coordinator's hub and on the direct path, where the fluid server is its client. The DEM's
// messages are the same on both paths, so the frames must be the same bits.
#include <gtest/gtest.h>

#include <filesystem>
#include <sstream>
#include <string>

#include "process_helpers.hpp"
#include "run.hpp"
#include "scene.hpp"

namespace {

namespace fs = std::filesystem;

const char* kSpheresInADuct = R"(name: "two spheres in a duct, Python DEM"
domain { size { x: 24e-6 y: 12e-6 z: 12e-6 } periodic_x: true }
gravity { z: -9.81 }
fluid { density: 1000 kinematic_viscosity: 1e-6 dx: 1e-6 tau: 0.8 pressure_gradient { x: 1e6 } }
particles {
  normal_stiffness: 20 restitution: 0.5 friction: 0.3
  particle { radius: 2.5e-6 density: 2500 position { x: 6e-6 y: 6e-6 z: 6e-6 } velocity { x: 0.3 } }
  particle { radius: 2.5e-6 density: 2500 position { x: 11.2e-6 y: 6e-6 z: 6e-6 } }
}
time { steps: 60 }
output { field_interval: 30 particle_interval: 10 report_interval: 10 }
)";

TEST(PythonDemCoupled, WritesTheSameFramesOnTheHubAndOnTheDirectPath) {
  const std::string python = LBMDEM_PYTHON;
  if (python.empty()) GTEST_SKIP() << "no Python 3 with pyzmq and protobuf was found at configure time (LBMDEM_PYTHON)";
  const auto scene = coord::parse_scene(kSpheresInADuct, "python_dem.pbtxt");
  const coord::CouplingPath paths[2] = {coord::CouplingPath::kHub, coord::CouplingPath::kDirect};
  fs::path dirs[2];
  for (int k = 0; k < 2; ++k) {
    coord::RunOptions opt;
    opt.out_dir = dirs[k] = it::out_dir(k == 0 ? "python_hub" : "python_direct");
    opt.server_dir = LBMDEM_BINARY_DIR;
    opt.dem_command = python + " " + LBMDEM_SOURCE_DIR +
                      "/examples/python_dem/dem_server.py --bind {endpoint} --proto-dir " + LBMDEM_BINARY_DIR +
                      "/python";
    opt.coupling = paths[k];
    opt.timeout = 30;  // the interpreter's start
    opt.progress = false;
    std::ostringstream log;
    ASSERT_EQ(coord::run_scene(scene, opt, log), 0) << log.str();
    EXPECT_NE(log.str().find(k == 0 ? "coupling over the hub" : "coupling over the direct path"), std::string::npos)
        << log.str();
  }
  EXPECT_EQ(it::frames(dirs[1] / "run.h5").size(), 3u * 3 + 7u * 11);  // 3 field and 7 particle frames
  it::expect_same_frames(dirs[0] / "run.h5", dirs[1] / "run.h5");
}

}  // namespace
