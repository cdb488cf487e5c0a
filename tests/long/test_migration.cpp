// Lateral migration of one neutrally buoyant sphere in the square duct (issue: the paper's
// studies, item 6; CTest label `long`): each scenes/paper/migration_*.pbtxt runs to its end and
// the sphere must have settled: it left its start, and over the last quarter of the run its
// distance from the centreline changed by less than 1 % of the half-width. Not against a number:
// the equilibrium distance, and the step the sphere first came within 1 % of it, are printed
// (docs/studies.md reports them).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "run.hpp"
#include "scene.hpp"

namespace {

namespace fs = std::filesystem;

struct Position {
  std::int64_t step;
  double y, z;
};

// step, mean_y and mean_z (a single sphere: its own) of every row of series.csv.
std::vector<Position> track(const fs::path& csv) {
  std::ifstream in(csv);
  std::string line, cell;
  std::getline(in, line);
  std::vector<std::string> header;
  for (std::stringstream h(line); std::getline(h, cell, ',');) header.push_back(cell);
  const auto column = [&](const std::string& name) {
    for (std::size_t k = 0; k < header.size(); ++k)
      if (header[k] == name) return k;
    ADD_FAILURE() << "no column " << name;
    return std::size_t(0);
  };
  const std::size_t cy = column("mean_y"), cz = column("mean_z");
  std::vector<Position> out;
  while (std::getline(in, line)) {
    std::vector<double> v;
    for (std::stringstream l(line); std::getline(l, cell, ',');) v.push_back(std::stod(cell));
    out.push_back({std::int64_t(v[0]), v[cy], v[cz]});
  }
  return out;
}

class Migration : public ::testing::TestWithParam<const char*> {};

TEST_P(Migration, TheSphereSettlesAtALateralPosition) {
  const std::string name = GetParam();
  const coord::ResolvedScene scene =
      coord::load_scene_file(std::string(LBMDEM_SOURCE_DIR) + "/scenes/paper/" + name + ".pbtxt");
  coord::RunOptions opt;
  opt.transport = coord::Transport::kInproc;
  opt.out_dir = fs::temp_directory_path() / ("lbmdem_long_" + name);
  opt.progress = false;
  std::ostringstream log;
  ASSERT_EQ(coord::run_scene(scene, opt, log), 0) << log.str();
  const auto t = track(opt.out_dir / "series.csv");
  ASSERT_GT(t.size(), 8u);
  const double yc = scene.origin[1] + 0.5 * scene.size[1], zc = scene.origin[2] + 0.5 * scene.size[2];
  const double half = 0.5 * scene.size[1];
  const auto r = [&](const Position& p) { return std::hypot(p.y - yc, p.z - zc); };
  const double start = std::hypot(scene.dem.particles().position(1) - yc, scene.dem.particles().position(2) - zc);
  const double end = r(t.back());
  double drift = 0;
  std::int64_t within = -1;  // the first step from which it stays within 1 % of H of the end
  for (const Position& p : t) {
    if (p.step >= t.back().step * 3 / 4) drift = std::max(drift, std::abs(r(p) - end));
    if (std::abs(r(p) - end) > 0.01 * half)
      within = -1;
    else if (within < 0)
      within = p.step;
  }
  std::printf("%s: start r/H = %.4f, end r/H = %.4f (y %.3f, z %.3f um from the centreline), within 1 %% of H "
              "from step %lld, last-quarter drift %.2e H\n",
              name.c_str(), start / half, end / half, (t.back().y - yc) * 1e6, (t.back().z - zc) * 1e6,
              static_cast<long long>(within), drift / half);
  EXPECT_GT(std::abs(end - start), 0.05 * half) << "the sphere did not migrate";
  EXPECT_LT(drift, 0.01 * half) << "still moving laterally over the last quarter of the run";
}

INSTANTIATE_TEST_SUITE_P(Paper, Migration,
                         ::testing::Values("migration_re50_a0.1", "migration_re101_a0.1", "migration_re50_a0.042",
                                           "migration_re101_a0.042"),
                         [](const auto& info) {
                           std::string n = info.param;
                           for (char& c : n)
                             if (c == '.') c = '_';
                           return n;
                         });

}  // namespace
