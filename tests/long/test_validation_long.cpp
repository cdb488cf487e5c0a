// The full validation cases (CTest label `long`, not in CI): each scene of scenes/validation/
// runs through the coordinator (inproc) and its figures are checked against the published
// reference. `scripts/test.sh --long -L long` runs them (tens of minutes on 2 cores).
#include <gtest/gtest.h>
#include <google/protobuf/util/json_util.h>
#include <hdf5.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <numbers>
#include <sstream>

#include "run.hpp"
#include "scene.hpp"
#include "summary.pb.h"

namespace {

namespace fs = std::filesystem;

struct Series {
  std::vector<std::map<std::string, double>> rows;
};

struct CaseRun {
  lbmdem::summary::Summary summary;
  Series series;
  coord::ResolvedScene scene;
  fs::path out_dir;
};

CaseRun run_scene_file(const std::string& name) {
  CaseRun r;
  r.scene = coord::load_scene_file(std::string(LBMDEM_SOURCE_DIR) + "/scenes/validation/" + name);
  coord::RunOptions opt;
  opt.transport = coord::Transport::kInproc;
  // Per test and scene: ctest runs the tests in parallel (scripts/test.sh --long: -j2), and two
  // tests run dkt.pbtxt (one run.h5 for both would collide on HDF5's file lock).
  std::string test = ::testing::UnitTest::GetInstance()->current_test_info()->name();
  std::replace(test.begin(), test.end(), '/', '_');  // parameterised tests: "Name/Param"
  opt.out_dir = fs::temp_directory_path() / ("lbmdem_long_" + test + "_" + name);
  r.out_dir = opt.out_dir;
  opt.progress = false;
  std::ostringstream log;
  EXPECT_EQ(coord::run_scene(r.scene, opt, log), 0) << log.str();
  std::ifstream js(opt.out_dir / "summary.json");
  std::stringstream ss;
  ss << js.rdbuf();
  EXPECT_TRUE(google::protobuf::util::JsonStringToMessage(ss.str(), &r.summary).ok());
  std::ifstream csv(opt.out_dir / "series.csv");
  std::string line, cell;
  std::getline(csv, line);
  std::vector<std::string> header;
  for (std::stringstream h(line); std::getline(h, cell, ',');) header.push_back(cell);
  while (std::getline(csv, line)) {
    std::map<std::string, double> row;
    std::stringstream l(line);
    for (const auto& key : header) {
      std::getline(l, cell, ',');
      row[key] = std::stod(cell);
    }
    r.series.rows.push_back(row);
  }
  return r;
}

// Abraham (1970), paper Eq. 26: C_D = C0 (1 + delta0 / sqrt(Re))^2, C0 = 0.292386, delta0 = 9.06.
double abraham_cd(double re) { return 0.292386 * std::pow(1 + 9.06 / std::sqrt(re), 2); }

// ten Cate et al. (2002): u_inf of each case (their Table 1), the terminal velocity in an
// unbounded fluid. In the 100 mm box the sphere (d/W = 0.15) peaks about 5 % lower
// (physics.md section 3), more at low Re where the walls reach further.
class TenCate : public ::testing::TestWithParam<std::pair<const char*, double>> {};

TEST_P(TenCate, PeakSpeedAndRest) {
  const auto [name, u_inf] = GetParam();
  const CaseRun r = run_scene_file(std::string("tencate_") + name + ".pbtxt");
  const double peak = r.summary.max_particle_speed();
  std::printf("ten Cate %s: peak %.4f m/s, u_inf %.4f m/s, ratio %.4f\n", name, peak, u_inf, peak / u_inf);
  // The box can only slow the sphere: the peak lies below u_inf, and within 12 % of it (the
  // wall retardation at d/W = 0.15 is 5 % at moderate Re and grows towards Stokes flow).
  EXPECT_LT(peak, u_inf);
  EXPECT_GT(peak, 0.88 * u_inf);
  // series.csv samples at least every 0.02 s (the comparison with the measured trajectories).
  ASSERT_GE(r.series.rows.size(), 2u);
  EXPECT_LE(r.series.rows[1].at("time") - r.series.rows[0].at("time"), 0.02 + 1e-9);
  // It reaches the floor: centre at one radius (7.5 mm) within 2 % of the radius (contact
  // overlap and the half-way wall position), nearly stopped. In E1's viscous oil the last
  // 0.1 mm drain slowly: at 4 s it still moves at 7 % of its peak speed, hence 10 %.
  EXPECT_NEAR(r.series.rows.back().at("mean_z"), 7.5e-3, 0.02 * 7.5e-3);
  EXPECT_LT(std::abs(r.series.rows.back().at("mean_vz")), 0.1 * peak);
}

INSTANTIATE_TEST_SUITE_P(Cases, TenCate,
                         ::testing::Values(std::make_pair("E1", 0.038), std::make_pair("E2", 0.060),
                                           std::make_pair("E3", 0.091), std::make_pair("E4", 0.128)),
                         [](const auto& info) { return std::string(info.param.first); });

// The paper's Table 2 at 10 cells per diameter: C_D (Eq. 25) at the terminal velocity against
// Abraham (Eq. 26) within 5 % for Re_p <= 10 (the bound; the box of 10 diameters slows
// the sphere by a few per cent, which raises the apparent C_D).
class Table2 : public ::testing::TestWithParam<const char*> {};

TEST_P(Table2, DragCoefficientAgainstAbraham) {
  const CaseRun r = run_scene_file(GetParam());
  const auto& dem = r.scene.dem;
  const double radius = dem.particles().radius(0), d = 2 * radius;
  const double rho = r.scene.fluid.rho0, nu = r.scene.fluid.nu, rho_p = dem.density(0);
  const double u = r.summary.max_particle_speed();
  const double weight = (rho_p - rho) * 4.0 / 3.0 * std::numbers::pi * radius * radius * radius * 9.81;
  const double cd = 2 * weight / (std::numbers::pi * rho * radius * radius * u * u);  // Eq. 25
  const double re = u * d / nu;
  std::printf("%s: u_t %.5f m/s, Re_p %.3f, C_D %.4f, Abraham %.4f, ratio %.4f\n", GetParam(), u, re, cd,
              abraham_cd(re), cd / abraham_cd(re));
  if (re <= 10) {
    EXPECT_NEAR(cd / abraham_cd(re), 1.0, 0.05);
  }
}

INSTANTIATE_TEST_SUITE_P(Cases, Table2,
                         ::testing::Values("settling_nu0.25_d10.pbtxt", "settling_nu0.5_d10.pbtxt",
                                           "settling_nu1_d10.pbtxt", "settling_nu2_d10.pbtxt"),
                         [](const auto& info) {
                           std::string s = info.param;
                           for (char& c : s)
                             if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
                           return s;
                         });

// Drafting, kissing, tumbling (Table 3): the trailing sphere catches up (drafting), the two
// touch (kissing), then the pair tumbles: the trailing sphere overtakes and ends lower.
// Positions [N][3] of every particle frame in run.h5, in step order.
std::vector<std::vector<double>> particle_positions(const fs::path& file) {
  std::vector<std::vector<double>> frames;
  hid_t f = H5Fopen(file.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  if (f < 0) return frames;
  hid_t g = H5Gopen2(f, "/particles", H5P_DEFAULT);
  hsize_t n = 0;
  H5Gget_num_objs(g, &n);
  for (hsize_t i = 0; i < n; ++i) {
    char name[64];
    H5Gget_objname_by_idx(g, i, name, sizeof name);
    hid_t d = H5Dopen2(g, (std::string(name) + "/position").c_str(), H5P_DEFAULT);
    hid_t sp = H5Dget_space(d);
    std::vector<double> pos(std::size_t(H5Sget_simple_extent_npoints(sp)));
    H5Dread(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, pos.data());
    H5Sclose(sp);
    H5Dclose(d);
    frames.push_back(pos);
  }
  H5Gclose(g);
  H5Fclose(f);
  return frames;
}

TEST(Dkt, DraftingKissingTumbling) {
  const CaseRun r = run_scene_file("dkt.pbtxt");
  EXPECT_LT(r.summary.max_overlap_ratio(), 0.01);  // never more than 1 % of the radius
  const auto frames = particle_positions(r.out_dir / "run.h5");
  ASSERT_GT(frames.size(), 10u);
  const double radius = 5e-4;
  // Particle 0 of the arrays is id 1, the trailing one, starting 12.5 cells above id 2.
  double min_gap = 1e9;
  std::size_t kiss = 0, overtaken = 0;
  for (std::size_t k = 0; k < frames.size(); ++k) {
    const auto& p = frames[k];
    const double dz = p[2] - p[5];
    const double gap = std::sqrt((p[0] - p[3]) * (p[0] - p[3]) + (p[1] - p[4]) * (p[1] - p[4]) + dz * dz) - 2 * radius;
    if (gap < min_gap) min_gap = gap, kiss = k;
    if (!overtaken && dz < 0) overtaken = k;
  }
  std::printf("DKT: closest gap %.3g m (%.3f radii) at frame %zu, overtaken at frame %zu of %zu\n", min_gap,
              min_gap / radius, kiss, overtaken, frames.size());
  // Drafting and kissing: the gap closes from 10.5 radii to contact (within 5 % of a radius:
  // lubrication is not resolved below a cell, so the spheres touch through the contact model).
  EXPECT_LT(min_gap, 0.05 * radius);
  // Tumbling: after the kiss the trailing sphere ends up below the leading one.
  EXPECT_GT(overtaken, 0u);
  EXPECT_GE(overtaken, kiss > 0 ? kiss - 1 : 0);
}

// The paper's section 3.3 with 3 mJ/m^2 (JKR): after kissing the pair stays bonded and settles
// together faster than the non-adhesive pair (which tumbles apart).
TEST(Dkt, AdhesivePairStaysBondedAndSettlesFaster) {
  const CaseRun plain = run_scene_file("dkt.pbtxt");
  const CaseRun sticky = run_scene_file("dkt_adhesive.pbtxt");
  const auto frames = particle_positions(sticky.out_dir / "run.h5");
  ASSERT_GT(frames.size(), 10u);
  const double radius = 5e-4;
  auto gap = [&](const std::vector<double>& p) {
    const double dx = p[0] - p[3], dy = p[1] - p[4], dz = p[2] - p[5];
    return std::sqrt(dx * dx + dy * dy + dz * dz) - 2 * radius;
  };
  std::size_t kiss = frames.size();
  for (std::size_t k = 0; k < frames.size(); ++k)
    if (gap(frames[k]) < 0.01 * radius) {
      kiss = k;
      break;
    }
  ASSERT_LT(kiss, frames.size()) << "the adhesive pair never touched";
  // Bonded from the kiss on: the gap never opens beyond the JKR breaking overlap (far below a
  // cell; 1 % of the radius is generous).
  double widest = -1e9;
  for (std::size_t k = kiss; k < frames.size(); ++k) widest = std::max(widest, gap(frames[k]));
  EXPECT_LT(widest, 0.01 * radius);
  // Faster: the time for the pair's centre to fall to 5 mm above the floor.
  auto arrival = [](const CaseRun& r) {
    for (const auto& row : r.series.rows)
      if (row.at("mean_z") < 5e-3) return row.at("time");
    return 1e9;
  };
  std::printf("DKT adhesive: bonded from frame %zu, widest gap after %.3g radii; arrival %.3f s against %.3f s\n", kiss,
              widest / radius, arrival(sticky), arrival(plain));
  EXPECT_LT(arrival(sticky), arrival(plain));
}

}  // namespace
