// The read-out a study needs, end to end over inproc: the agglomerate labels, wall contacts and
// contact pairs of the particle frames and the agglomerate table of agglomerates.csv, checked
// against the contact graph and the positions they come from; the table kept across a resume.
#include <gtest/gtest.h>
#include <hdf5.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <map>
#include <numeric>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "inproc_run.hpp"
#include "process_helpers.hpp"

namespace {

namespace fs = std::filesystem;
using it::inproc;

// 80 adhesive particles (30 mJ/m^2) placed by a fill, thrown down at 0.2 m/s onto the floor of a
// box periodic in x and y: they stick to the floor and to each other within the 2000 steps.
const char* const kScene = R"(name: "readout"
domain { size { x: 40e-6 y: 40e-6 z: 40e-6 } periodic_x: true periodic_y: true }
gravity { z: -9.81 }
particles {
  contact_model: JKR youngs_modulus: 0.99e9 poisson_ratio: 0.31 surface_energy: 30e-3
  restitution: 0.6 friction: 0.3 critical_rolling_angle: 0.01
  fill { count: 80 radius: 2.5e-6 density: 1400 seed: 7 velocity { z: -0.2 } }
}
time { steps: 2000 dt: 1e-7 }
output { particle_interval: 1000 report_interval: 500 }
)";

struct Row {
  std::int64_t step, agglomerate, size, far_id, near_id, wall_members;
  std::array<double, 3> box;
  double box_distance, far_distance, near_distance;
};

std::vector<Row> read_table(const fs::path& file) {
  std::istringstream in(it::slurp(file));
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line,
            "step,time,agglomerate,size,centre_x,centre_y,centre_z,box_x,box_y,box_z,box_distance,far_id,far_distance,"
            "near_id,near_distance,wall_members");
  std::vector<Row> rows;
  while (std::getline(in, line)) {
    std::vector<double> v;
    std::istringstream cells(line);
    for (std::string c; std::getline(cells, c, ',');) v.push_back(std::stod(c));
    EXPECT_EQ(v.size(), 16u) << line;
    if (v.size() != 16) continue;
    rows.push_back({std::int64_t(v[0]), std::int64_t(v[2]), std::int64_t(v[3]), std::int64_t(v[11]),
                    std::int64_t(v[13]), std::int64_t(v[15]), {v[7], v[8], v[9]}, v[10], v[12], v[14]});
  }
  return rows;
}

// Components of the contact graph by union-find: the root of each index.
std::vector<std::size_t> components(const std::vector<std::int64_t>& ids, const std::vector<std::int64_t>& pairs) {
  std::map<std::int64_t, std::size_t> index;
  for (std::size_t i = 0; i < ids.size(); ++i) index[ids[i]] = i;
  std::vector<std::size_t> parent(ids.size());
  std::iota(parent.begin(), parent.end(), 0);
  auto root = [&](std::size_t i) {
    while (parent[i] != i) i = parent[i] = parent[parent[i]];
    return i;
  };
  for (std::size_t k = 0; k + 1 < pairs.size(); k += 2) parent[root(index.at(pairs[k]))] = root(index.at(pairs[k + 1]));
  std::vector<std::size_t> out(ids.size());
  for (std::size_t i = 0; i < ids.size(); ++i) out[i] = root(i);
  return out;
}

TEST(StudyReadout, TheAgglomerateTableFollowsTheContactGraph) {
  const fs::path dir = it::out_dir("readout");
  const coord::ResolvedScene scene = coord::parse_scene(kScene, "readout.pbtxt");
  ASSERT_EQ(scene.dem.particles().id_size(), 80);
  std::ostringstream log;
  ASSERT_EQ(coord::run_scene(scene, inproc(dir / "run"), log), 0) << log.str();

  const fs::path h5 = dir / "run" / "run.h5";
  const std::string frame = "/particles/0000002000/";
  const auto ids = it::read_dataset<std::int64_t>(h5, frame + "id", H5T_NATIVE_INT64);
  const auto x = it::read_dataset<double>(h5, frame + "position", H5T_NATIVE_DOUBLE);
  const auto radius = it::read_dataset<double>(h5, frame + "radius", H5T_NATIVE_DOUBLE);
  const auto label = it::read_dataset<std::int64_t>(h5, frame + "agglomerate", H5T_NATIVE_INT64);
  const auto wall = it::read_dataset<std::uint8_t>(h5, frame + "wall_contact", H5T_NATIVE_UINT8);
  const auto pairs = it::read_dataset<std::int64_t>(h5, frame + "contact_pairs", H5T_NATIVE_INT64);
  const std::size_t n = ids.size();
  ASSERT_EQ(n, 80u);
  ASSERT_EQ(label.size(), n);
  ASSERT_EQ(wall.size(), n);

  // The labels partition the particles as the contact graph's components do.
  const auto comp = components(ids, pairs);
  std::map<std::int64_t, std::set<std::size_t>> label_to_comp;
  std::map<std::size_t, std::set<std::int64_t>> comp_to_label;
  for (std::size_t i = 0; i < n; ++i) {
    label_to_comp[label[i]].insert(comp[i]);
    comp_to_label[comp[i]].insert(label[i]);
  }
  for (const auto& [l, c] : label_to_comp) EXPECT_EQ(c.size(), 1u) << "agglomerate " << l << " joins components";
  for (const auto& [c, l] : comp_to_label) EXPECT_EQ(l.size(), 1u) << "a component has several labels";

  // Wall contacts: resting on the floor (overlapping it) is a contact; a micrometre above it, or
  // clear of the ceiling by more, none (beyond any JKR neck: a0 of 30 mJ/m^2 is some 0.1 um).
  int on_floor = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const double gap = std::min(x[3 * i + 2], 40e-6 - x[3 * i + 2]) - radius[i];
    if (gap < 0) {
      EXPECT_EQ(wall[i], 1) << "particle " << ids[i] << " overlaps a wall by " << -gap;
    }
    if (gap > 1e-6) {
      EXPECT_EQ(wall[i], 0) << "particle " << ids[i] << " is " << gap << " m from the walls";
    }
    on_floor += wall[i];
  }

  // The table's rows of the step: one per label, sizes descending, members' wall contacts
  // counted, and far and near members the farthest and nearest from the centreline (the x axis
  // through the box centre: no pressure gradient), by the minimum image in y.
  const auto rows = read_table(dir / "run" / "agglomerates.csv");
  std::vector<Row> last;
  for (const Row& r : rows)
    if (r.step == 2000) last.push_back(r);
  ASSERT_EQ(last.size(), label_to_comp.size());
  int checked_boxes = 0, pairs_found = 0;
  for (std::size_t k = 0; k < last.size(); ++k) {
    const Row& r = last[k];
    ASSERT_EQ(r.agglomerate, std::int64_t(k));
    if (k > 0) {
      EXPECT_LE(r.size, last[k - 1].size);
    }
    std::vector<std::size_t> members;
    for (std::size_t i = 0; i < n; ++i)
      if (label[i] == r.agglomerate) members.push_back(i);
    EXPECT_EQ(std::int64_t(members.size()), r.size);
    pairs_found += r.size > 1;
    std::int64_t walls = 0;
    double far = -1, near = 1e300;
    std::int64_t far_id = -1, near_id = -1;
    auto dist = [&](std::size_t i) {
      double dy = x[3 * i + 1] - 20e-6;
      dy -= 40e-6 * std::round(dy / 40e-6);
      const double dz = x[3 * i + 2] - 20e-6;
      return std::hypot(dy, dz);
    };
    for (std::size_t i : members) {
      walls += wall[i];
      if (dist(i) > far) far = dist(i), far_id = ids[i];
      if (dist(i) < near) near = dist(i), near_id = ids[i];
    }
    EXPECT_EQ(r.wall_members, walls) << "agglomerate " << k;
    EXPECT_EQ(r.far_id, far_id) << "agglomerate " << k;
    EXPECT_EQ(r.near_id, near_id) << "agglomerate " << k;
    // The table holds 10 significant digits: within half a unit of the last.
    EXPECT_NEAR(r.far_distance, far, 5e-10 * far) << "agglomerate " << k;
    EXPECT_NEAR(r.near_distance, near, 5e-10 * near) << "agglomerate " << k;
    // The circumscribed box, members unwrapped by the minimum image about the first one (the
    // contact paths' unwrapping gives the same for an agglomerate under half the box across).
    std::array<double, 3> lo{1e300, 1e300, 1e300}, hi{-1e300, -1e300, -1e300};
    for (std::size_t i : members)
      for (int a = 0; a < 3; ++a) {
        double c = x[3 * i + a];
        if (a < 2) c -= 40e-6 * std::round((c - x[3 * members[0] + a]) / 40e-6);
        lo[a] = std::min(lo[a], c - radius[i]);
        hi[a] = std::max(hi[a], c + radius[i]);
      }
    if (hi[0] - lo[0] > 20e-6 || hi[1] - lo[1] > 20e-6) continue;
    ++checked_boxes;
    for (int a = 0; a < 3; ++a) {
      double c = 0.5 * (lo[a] + hi[a]);
      if (a < 2) c -= 40e-6 * std::floor(c / 40e-6);
      EXPECT_NEAR(r.box[a], c, 5e-10 * std::abs(c)) << "agglomerate " << k << " axis " << a;
    }
  }
  // Not a vacuous pass: agglomerates, wall contacts and boxes were there to check.
  EXPECT_GT(pairs_found, 0);
  EXPECT_GT(on_floor, 0);
  EXPECT_GT(checked_boxes, 10);
  std::printf("step 2000: %zu agglomerates (%d of more than one particle), %d particles on a wall, %zu contacts\n",
              last.size(), pairs_found, on_floor, pairs.size() / 2);
}

// A run resumed from its checkpoint at step 1500 ends with the same agglomerates.csv as the run
// that went through (the rows after the checkpoint are written again, none twice).
TEST(StudyReadout, TheTableSurvivesAResume) {
  const fs::path dir = it::out_dir("readout_resume");
  const coord::ResolvedScene scene = coord::parse_scene(kScene, "readout.pbtxt");
  coord::RunOptions opt = inproc(dir / "ref");
  opt.checkpoint_every = 1500;
  std::ostringstream log;
  ASSERT_EQ(coord::run_scene(scene, opt, log), 0) << log.str();
  const std::string reference = it::slurp(dir / "ref" / "agglomerates.csv");
  const std::string resumed = it::resume_a_copy(dir / "ref", dir / "again");
  EXPECT_NE(resumed.find("resumed at step 1500 of 2000"), std::string::npos) << resumed;
  EXPECT_EQ(it::slurp(dir / "again" / "agglomerates.csv"), reference);
  it::expect_same_frames(dir / "ref" / "run.h5", dir / "again" / "run.h5");
}

}  // namespace
