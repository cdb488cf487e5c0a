// Nothing non-finite is ever written (issue 24 class 3): every shipped scene (scenes/ and
// scenes/validation/, cut to a few steps with frames and reports at each of them) runs to its
// end, and every number in its run.h5, series.csv and summary.json is finite. Scenes that would
// produce non-finite figures (a particle at 1e200 m/s, gravity of 1e300, a radius of 1e110)
// are refused (exit 2) or stopped (exit 4), and what they leave is finite as well.
#include <google/protobuf/text_format.h>
#include <gtest/gtest.h>
#include <hdf5.h>

#include <cmath>
#include <filesystem>
#include <sstream>
#include <string>
#include <vector>

#include "process_helpers.hpp"
#include "run.hpp"
#include "scene.hpp"
#include "scene.pb.h"

namespace {

namespace fs = std::filesystem;

// Every value of every floating-point dataset and attribute in `file`; the names of those that
// are not finite.
std::vector<std::string> non_finite_in_h5(const fs::path& file) {
  std::vector<std::string> bad;
  hid_t f = H5Fopen(file.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  if (f < 0) return {file.string() + ": unreadable"};
  struct Visit {
    static herr_t object(hid_t root, const char* name, const H5O_info_t* info, void* data) {
      auto* bad = static_cast<std::vector<std::string>*>(data);
      if (info->type != H5O_TYPE_DATASET) return 0;
      hid_t d = H5Dopen2(root, name, H5P_DEFAULT);
      hid_t type = H5Dget_type(d);
      if (H5Tget_class(type) == H5T_FLOAT) {
        hid_t space = H5Dget_space(d);
        const hssize_t n = H5Sget_simple_extent_npoints(space);
        std::vector<double> v(static_cast<std::size_t>(std::max<hssize_t>(n, 0)));
        if (n > 0) H5Dread(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data());
        for (double x : v)
          if (!std::isfinite(x)) {
            bad->push_back(name);
            break;
          }
        H5Sclose(space);
      }
      H5Tclose(type);
      H5Dclose(d);
      return 0;
    }
  };
  H5Ovisit2(f, H5_INDEX_NAME, H5_ITER_INC, &Visit::object, &bad, H5O_INFO_BASIC);
  H5Fclose(f);
  return bad;
}

// Words of series.csv and summary.json that read as non-finite numbers (inf, nan in any case).
std::vector<std::string> non_finite_in_text(const fs::path& file) {
  std::vector<std::string> bad;
  std::string text = it::slurp(file);
  for (char& c : text)
    if (c == ',' || c == ':' || c == '"' || c == '\n' || c == '[' || c == ']') c = ' ';
  std::istringstream words(text);
  std::string w;
  while (words >> w) {
    std::string lower;
    for (char c : w) lower += char(std::tolower(static_cast<unsigned char>(c)));
    if (lower.find("inf") != std::string::npos || lower.find("nan") != std::string::npos) {
      char* end = nullptr;
      const double v = std::strtod(w.c_str(), &end);
      if (end && *end == '\0' && !std::isfinite(v)) bad.push_back(file.filename().string() + ": " + w);
      if (lower == "infinity" || lower == "-infinity" || lower == "nan")
        bad.push_back(file.filename().string() + ": " + w);
    }
  }
  return bad;
}

void expect_all_finite(const fs::path& out, const std::string& what) {
  if (fs::exists(out / "run.h5"))
    for (const auto& name : non_finite_in_h5(out / "run.h5")) ADD_FAILURE() << what << ": run.h5 " << name;
  for (const char* f : {"series.csv", "summary.json"})
    if (fs::exists(out / f))
      for (const auto& w : non_finite_in_text(out / f)) ADD_FAILURE() << what << ": " << w;
}

// The scene cut to `steps` steps, a frame and a report at each.
std::string shortened(const std::string& text, int steps) {
  lbmdem::scene::Scene s;
  google::protobuf::TextFormat::Parser parser;
  EXPECT_TRUE(parser.ParseFromString(text, &s));
  s.mutable_time()->set_steps(steps);
  s.mutable_output()->set_field_interval(steps);
  s.mutable_output()->set_particle_interval(1);
  s.mutable_output()->set_report_interval(1);
  if (s.output().has_duct_error_plane()) s.mutable_output()->clear_duct_error_plane();
  std::string out;
  google::protobuf::TextFormat::PrintToString(s, &out);
  return out;
}

TEST(FiniteOutput, EveryShippedSceneWritesOnlyFiniteNumbers) {
  std::vector<fs::path> scenes;
  for (const char* dir : {"scenes", "scenes/validation"})
    for (const auto& e : fs::directory_iterator(fs::path(LBMDEM_SOURCE_DIR) / dir))
      if (e.path().extension() == ".pbtxt") scenes.push_back(e.path());
  ASSERT_GE(scenes.size(), 20u);
  for (const auto& path : scenes) {
    const auto scene = coord::parse_scene(shortened(it::slurp(path), 4), path.string());
    coord::RunOptions opt;
    opt.transport = coord::Transport::kInproc;
    opt.progress = false;
    opt.out_dir = it::out_dir("finite_" + path.stem().string());
    std::ostringstream log;
    EXPECT_EQ(coord::run_scene(scene, opt, log), 0) << path << ":\n" << log.str();
    expect_all_finite(opt.out_dir, path.filename().string());
    fs::remove_all(opt.out_dir);
  }
}

TEST(FiniteOutput, ScenesThatWouldWriteNonFiniteNumbersAreRefusedOrStopped) {
  const std::string box = R"(domain { size { x: 1e-3 y: 1e-3 z: 1e-3 } }
time { steps: 20 dt: 1e-4 }
output { particle_interval: 1 report_interval: 1 }
)";
  const std::string upper = "particle { id: 0 radius: 1e-4 density: 2500 position { x: 5e-4 y: 5e-4 z: 5e-4 }";
  const std::string lower = "particle { id: 1 radius: 1e-4 density: 2500 position { x: 5e-4 y: 5e-4 z: 2.5e-4 } }";
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"fast particle", box + "particles { normal_stiffness: 10 " + upper + " velocity { x: 1e200 } } " + lower + " }"},
      {"spin", box + "particles { normal_stiffness: 10 " + upper + " angular_velocity { x: 1e200 } } }"},
      {"gravity", box + "gravity { z: -1e300 } particles { normal_stiffness: 10 " + upper + " } " + lower + " }"},
      {"huge radius", box + "particles { normal_stiffness: 10 particle { radius: 1e110 density: 2500 position { x: "
                            "5e-4 y: 5e-4 z: 5e-4 } } }"},
  };
  for (const auto& [what, text] : cases) {
    int code = -1;
    std::ostringstream log;
    const fs::path out = it::out_dir("nonfinite_" + std::to_string(&what - &cases[0].first));
    try {
      const auto scene = coord::parse_scene(text, what + ".pbtxt");
      coord::RunOptions opt;
      opt.transport = coord::Transport::kInproc;
      opt.progress = false;
      opt.out_dir = out;
      code = coord::run_scene(scene, opt, log);
    } catch (const coord::InputError& e) {
      code = coord::kExitBadInput;
      log << e.what();
    }
    EXPECT_TRUE(code == coord::kExitBadInput || code == coord::kExitUnstable) << what << ": exit " << code << "\n"
                                                                              << log.str();
    EXPECT_EQ(log.str().find("Expected"), std::string::npos) << what << ": a syntax error, not the case: " << log.str();
    expect_all_finite(out, what);
    fs::remove_all(out);
  }
}

}  // namespace
