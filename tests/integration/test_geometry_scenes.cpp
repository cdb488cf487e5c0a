// Scenes with triangulated walls, end to end over inproc: every Table 6 curved-channel case as a
// reduced run, the straight channel as the slot it is, a particle settling on an STL floor.
#include <gtest/gtest.h>
#include <hdf5.h>

#include <cmath>
#include <filesystem>
#include <sstream>
#include <string>
#include <vector>

#include "geometry/stl.hpp"
#include "inproc_run.hpp"
#include "process_helpers.hpp"
#include "checkpoint.hpp"
#include "run.hpp"
#include "scene.hpp"

namespace {

namespace fs = std::filesystem;
using it::h5_groups;
using it::inproc;
using it::out_dir;

std::vector<double> read_doubles(const fs::path& file, const std::string& dataset) {
  return it::read_dataset<double>(file, dataset, H5T_NATIVE_DOUBLE);
}


bool solid_at(const coord::ResolvedScene& r, double x, double y, double z) {
  const auto& f = r.fluid;
  const int i = std::clamp(int(std::floor((x - r.origin[0]) / f.dx)), 0, f.nx - 1);
  const int j = std::clamp(int(std::floor((y - r.origin[1]) / f.dx)), 0, f.ny - 1);
  const int k = std::clamp(int(std::floor((z - r.origin[2]) / f.dx)), 0, f.nz - 1);
  return f.solid[(std::size_t(k) * f.ny + j) * f.nx + i] != 0;
}

// Each case of Table 6 (tools/make_paper_scenes.py) runs 40 coupling steps: the scene is
// accepted, the channel is where the particles are, and none of them ends inside the solid.
TEST(GeometryScenes, EachTable6CaseRunsAsAReducedScene) {
  for (int c = 1; c <= 7; ++c) {
    const fs::path file =
        fs::path(LBMDEM_SOURCE_DIR) / "scenes" / "paper" / ("curved_case" + std::to_string(c) + ".pbtxt");
    coord::ResolvedScene r = coord::load_scene_file(file.string());
    ASSERT_FALSE(r.fluid.solid.empty()) << file;
    r.steps = 40;
    r.field_interval = r.particle_interval = 40;
    r.report_interval = 20;
    coord::RunOptions opt = inproc(out_dir("channel_case" + std::to_string(c)));
    std::ostringstream log;
    ASSERT_EQ(coord::run_scene(r, opt, log), 0) << file << "\n" << log.str();
    const auto x = read_doubles(opt.out_dir / "run.h5", "/particles/0000000040/position");
    ASSERT_EQ(x.size(), 3u * r.dem.particles().id_size());
    for (std::size_t p = 0; p < x.size() / 3; ++p)
      EXPECT_FALSE(solid_at(r, x[3 * p], x[3 * p + 1], x[3 * p + 2])) << "case " << c << ": particle " << p;
  }
}

// alpha = 180: the generator's channel is a straight slot of the aperture, centred in the box:
// its solid cells are exactly those whose centre is more than h = 10 um from the mid-plane.
TEST(GeometryScenes, TheStraightChannelIsTheSlot) {
  const fs::path file = fs::path(LBMDEM_SOURCE_DIR) / "scenes" / "curved_channel" / "clean_alpha180.pbtxt";
  const coord::ResolvedScene r = coord::load_scene_file(file.string());
  const auto& f = r.fluid;
  const double mid = r.origin[2] + 0.5 * r.size[2], h = 10e-6;
  int fluid_cells = 0;
  for (int k = 0; k < f.nz; ++k) {
    const double z = r.origin[2] + (k + 0.5) * f.dx;
    const bool solid = std::abs(z - mid) > h;
    for (int j = 0; j < f.ny; ++j)
      for (int i = 0; i < f.nx; ++i) {
        ASSERT_EQ(f.solid[(std::size_t(k) * f.ny + j) * f.nx + i] != 0, solid) << "cell " << i << " " << j << " " << k;
        fluid_cells += !solid;
      }
  }
  EXPECT_EQ(fluid_cells, 20 * f.nx * f.ny);  // 20 cells across
}

// fluid.smooth_walls: the cells the 60 degree channel's walls cut become fluid cells with their
// solid share, and a reduced run of case 1 with them goes through.
TEST(GeometryScenes, SmoothWallsGiveTheCutCellsTheirSolidShare) {
  const fs::path file = fs::path(LBMDEM_SOURCE_DIR) / "scenes" / "paper" / "curved_case1.pbtxt";
  std::string text = it::slurp(file);
  const std::string tau = "tau: 0.65";
  text.replace(text.find(tau), tau.size(), "tau: 0.65 smooth_walls: true");
  coord::ResolvedScene r = coord::parse_scene(text, file.string());
  const coord::ResolvedScene staircase = coord::load_scene_file(file.string());
  ASSERT_FALSE(r.fluid.wall_cells.empty());
  double solid_volume = 0, staircase_volume = 0;
  for (std::size_t k = 0; k < r.fluid.wall_cells.size(); ++k) {
    EXPECT_GT(r.fluid.wall_fraction[k], 0);
    EXPECT_LE(r.fluid.wall_fraction[k], 1);
    EXPECT_EQ(r.fluid.solid[std::size_t(r.fluid.wall_cells[k])], 0);
    solid_volume += r.fluid.wall_fraction[k];
  }
  for (std::size_t c = 0; c < r.fluid.solid.size(); ++c) {
    solid_volume += r.fluid.solid[c];
    staircase_volume += staircase.fluid.solid[c];
  }
  // The exact fluid volume: the profile's area aperture (P/2 + P/(2 cos theta)) (channel.hpp),
  // theta = 90 - 60/2 degrees, times the width; in cells of 1 um. The smooth walls' solid share
  // sums to it within 0.05 % of the fluid volume (8^3 sample points per cut cell: a plane's
  // sampling errors of either sign over some 1.2e4 cut cells); the staircase is further off.
  const double fluid_exact = 20 * (65 + 65 / std::cos(M_PI / 3)) * 30;
  const double box = double(r.fluid.cells());
  std::printf("fluid volume of the 60 degree channel: exact %.0f, smooth walls %.1f, staircase %.0f cells\n",
              fluid_exact, box - solid_volume, box - staircase_volume);
  EXPECT_NEAR(box - solid_volume, fluid_exact, 5e-4 * fluid_exact);
  r.steps = 20;
  r.field_interval = r.particle_interval = r.report_interval = 20;
  coord::RunOptions opt = inproc(out_dir("channel_smooth"));
  std::ostringstream log;
  ASSERT_EQ(coord::run_scene(r, opt, log), 0) << log.str();
}

// A curved-channel case (shortened to 60 steps) resumed from its checkpoint at step 40 writes
// the same frames as the run that went through (the geometry is rebuilt from the saved scene).
TEST(GeometryScenes, AChannelRunResumesBitForBit) {
  const fs::path file = fs::path(LBMDEM_SOURCE_DIR) / "scenes" / "paper" / "curved_case3.pbtxt";
  std::string text = it::slurp(file);
  const auto set = [&](const std::string& from, const std::string& to) {
    const auto at = text.find(from);
    ASSERT_NE(at, std::string::npos) << from;
    text.replace(at, text.find('\n', at) - at, to);
  };
  set("time {", "time { steps: 60 }");
  set("output {", "output { field_interval: 20 particle_interval: 20 report_interval: 20 }");
  const coord::ResolvedScene scene = coord::parse_scene(text, file.string());
  const fs::path dir = out_dir("channel_resume");
  coord::RunOptions opt = inproc(dir / "ref");
  opt.checkpoint_every = 40;
  std::ostringstream log;
  ASSERT_EQ(coord::run_scene(scene, opt, log), 0) << log.str();
  const std::string resumed = it::resume_a_copy(dir / "ref", dir / "again");
  EXPECT_NE(resumed.find("resumed at step 40 of 60"), std::string::npos) << resumed;
  it::expect_same_frames(dir / "ref" / "run.h5", dir / "again" / "run.h5");
}

// A DEM-only scene: a sphere dropped onto a floor read from a binary STL (in micrometres) comes
// to rest on it: its centre one radius above, less the Hertz overlap under its weight.
TEST(GeometryScenes, AParticleComesToRestOnAnStlFloor) {
  const fs::path dir = out_dir("stl_floor_input");
  fs::create_directories(dir);
  geom::Surface floor =
      geom::weld("floor", {{geom::Vec3(0, 0, 100), geom::Vec3(4000, 0, 100), geom::Vec3(4000, 4000, 100)},
                           {geom::Vec3(0, 0, 100), geom::Vec3(4000, 4000, 100), geom::Vec3(0, 4000, 100)}});
  geom::write_stl_binary((dir / "floor.stl").string(), floor);
  const std::string text = R"(name: "sphere on an STL floor"
domain { size { x: 4e-3 y: 4e-3 z: 4e-3 } }
geometry { surface { name: "floor" stl { path: ")" +
                           (dir / "floor.stl").string() + R"(" scale: 1e-6 } } }
gravity { z: -9.81 }
time { steps: 4000 dt: 1e-4 }
particles {
  normal_stiffness: 200 restitution: 0.3 friction: 0.3
  particle { radius: 2e-4 density: 2500 position { x: 2e-3 y: 2e-3 z: 6e-4 } }
}
output { particle_interval: 4000 report_interval: 1000 }
)";
  const coord::ResolvedScene r = coord::parse_scene(text, (dir / "scene.pbtxt").string());
  coord::RunOptions opt = inproc(out_dir("stl_floor"));
  std::ostringstream log;
  ASSERT_EQ(coord::run_scene(r, opt, log), 0) << log.str();
  const auto x = read_doubles(opt.out_dir / "run.h5", "/particles/0000004000/position");
  const double m = 2500 * 4.0 / 3.0 * M_PI * 8e-12, overlap = m * 9.81 / 200;  // linear spring at rest
  // The bounce has decayed (e = 0.3, 0.4 s of rest): to 1 % of the static overlap.
  EXPECT_NEAR(x[2], 1e-4 + 2e-4 - overlap, 0.01 * overlap);
}

}  // namespace
