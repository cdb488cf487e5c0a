// The bad-input corpus tests/bad_scenes/: every scene is wrong in one way, named by its last
// line "# expect: TEXT". `coordinator run` must refuse each with exit 2 and a message that
// names the file and contains TEXT (the line and the field), start no server and not crash.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <utility>
#include "run_command.hpp"

namespace {

using test_helpers::run_command;

namespace fs = std::filesystem;

std::string expectation(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  std::string line, last;
  while (std::getline(in, line))
    if (line.rfind("# expect: ", 0) == 0) last = line.substr(10);
  return last;
}

TEST(BadScenes, EachIsRefusedWithExit2NamingFileLineAndField) {
  const fs::path dir = fs::path(LBMDEM_SOURCE_DIR) / "tests" / "bad_scenes";
  const std::string coordinator = std::string(LBMDEM_BINARY_DIR) + "/coordinator";
  int count = 0;
  for (const auto& entry : fs::directory_iterator(dir)) {
    if (entry.path().extension() != ".pbtxt") continue;
    ++count;
    const std::string expect = expectation(entry.path());
    ASSERT_FALSE(expect.empty()) << entry.path() << " has no '# expect:' line";
    const fs::path out = fs::temp_directory_path() / ("lbmdem_bad_" + entry.path().stem().string());
    fs::remove_all(out);
    // `run`, not `check`: a refused scene must not start a server or create output.
    const auto [output, status] =
        run_command(coordinator + " run '" + entry.path().string() + "' --out '" + out.string() + "'");
    ASSERT_TRUE(WIFEXITED(status)) << entry.path() << " crashed:\n" << output;
    EXPECT_EQ(WEXITSTATUS(status), 2) << entry.path() << ":\n" << output;
    EXPECT_NE(output.find(entry.path().string()), std::string::npos) << "file not named: " << output;
    EXPECT_NE(output.find(expect), std::string::npos)
        << entry.path().filename() << ": expected \"" << expect << "\" in:\n"
        << output;
    EXPECT_EQ(output.find("started"), std::string::npos) << "a server was started: " << output;
    EXPECT_FALSE(fs::exists(out)) << "output written for a refused scene";
  }
  EXPECT_GE(count, 40);
}

// An --out that cannot be a directory is bad input found before any server starts: exit 2 with
// a message, no crash (it was an uncaught filesystem_error), nothing created.
TEST(BadScenes, UnwritableOutputDirectoryIsRefusedBeforeAnyServerStarts) {
  const std::string tag = std::to_string(getpid());
  const fs::path file = fs::temp_directory_path() / ("lbmdem_out_is_a_file_" + tag);
  std::ofstream(file) << "not a directory\n";
  // A scene of a few DEM steps: should the check let the run through, it ends at once.
  const fs::path scene = fs::temp_directory_path() / ("lbmdem_out_scene_" + tag + ".pbtxt");
  std::ofstream(scene) << "domain { size { x: 1e-3 y: 1e-3 z: 1e-3 } }\ntime { steps: 2 dt: 1e-4 }\n"
                          "particles { normal_stiffness: 10 particle { radius: 1e-4 density: 2500 "
                          "position { x: 5e-4 y: 5e-4 z: 5e-4 } } }\n";
  const std::string coordinator = std::string(LBMDEM_BINARY_DIR) + "/coordinator";
  for (const fs::path& out : {file, file / "sub"}) {
    const auto [output, status] =
        run_command(coordinator + " run '" + scene.string() + "' --timeout 5 --out '" + out.string() + "'");
    ASSERT_TRUE(WIFEXITED(status)) << output;
    EXPECT_EQ(WEXITSTATUS(status), 2) << output;
    EXPECT_NE(output.find("--out " + out.string() + ": " + file.string() + " exists and is not a directory"),
              std::string::npos)
        << output;
    EXPECT_EQ(output.find("started"), std::string::npos) << "a server was started: " << output;
  }
  EXPECT_TRUE(fs::is_regular_file(file));
  fs::remove(file);
  fs::remove(scene);
}

// An --out the system cannot hold (issue 24 class 6): under a file system that takes no files, a
// name over NAME_MAX, a path over PATH_MAX. Each refused with exit 2 before any server starts.
TEST(BadScenes, OutputPathsTheSystemCannotHoldAreRefusedBeforeAnyServerStarts) {
  const std::string tag = std::to_string(getpid());
  const fs::path scene = fs::temp_directory_path() / ("lbmdem_out_scene2_" + tag + ".pbtxt");
  std::ofstream(scene) << "domain { size { x: 1e-3 y: 1e-3 z: 1e-3 } }\ntime { steps: 2 dt: 1e-4 }\n"
                          "particles { normal_stiffness: 10 particle { radius: 1e-4 density: 2500 "
                          "position { x: 5e-4 y: 5e-4 z: 5e-4 } } }\n";
  const std::string coordinator = std::string(LBMDEM_BINARY_DIR) + "/coordinator";
  std::string deep = fs::temp_directory_path().string();
  while (deep.size() < 5000) deep += "/" + std::string(200, 'd');
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"/proc/lbmdem_" + tag, "cannot create anything in /proc"},
      {(fs::temp_directory_path() / std::string(300, 'n')).string(), "bytes long; the system allows 255"},
      {deep, "bytes long; the system allows 4095"},
  };
  for (const auto& [out, expect] : cases) {
    const auto [output, status] =
        run_command(coordinator + " run '" + scene.string() + "' --timeout 5 --out '" + out + "'");
    ASSERT_TRUE(WIFEXITED(status)) << output;
    EXPECT_EQ(WEXITSTATUS(status), 2) << output;
    EXPECT_NE(output.find(expect), std::string::npos) << output;
    EXPECT_EQ(output.find("started"), std::string::npos) << "a server was started: " << output;
  }
  fs::remove(scene);
}

// Command-line values are checked as given (issue 24 class 9): an option given empty, a NaN or
// a count of zero is bad input with a message naming the option, never a silent default.
TEST(BadScenes, CommandLineValuesAreCheckedAsGiven) {
  const std::string coordinator = std::string(LBMDEM_BINARY_DIR) + "/coordinator";
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"run --checkpoint-every 0", "--checkpoint-every: must be a whole number of coupling steps >= 1, got '0'"},
      {"run --checkpoint-every 2.5", "--checkpoint-every: must be a whole number of coupling steps >= 1"},
      {"resume /nonexistent --checkpoint-every -3", "--checkpoint-every: must be a whole number"},
      {"run --timeout nan", "--timeout: must be a number of seconds in [0.001, 1e+06], got 'nan'"},
      {"run --timeout 1e9", "--timeout: must be a number of seconds in"},
      {"run --dem-command ''", "--dem-command: the command must not be empty"},
      {"run --fluid-command ''", "--fluid-command: the command must not be empty"},
      {"run --dem ''", "--dem: the endpoint must not be empty"},
      {"run --out ''", "--out: the directory must not be empty"},
      {"check ''", "the scene file name must not be empty"},
      {"run ''", "the scene file name must not be empty"},
      {"resume ''", "the run directory must not be empty"},
  };
  for (const auto& [args, expect] : cases) {
    const auto [output, status] = run_command(coordinator + " " + args);
    ASSERT_TRUE(WIFEXITED(status)) << args << ": " << output;
    EXPECT_EQ(WEXITSTATUS(status), 2) << args << ": " << output;
    EXPECT_NE(output.find(expect), std::string::npos) << args << ": " << output;
    EXPECT_EQ(output.find("started"), std::string::npos) << args << ": a server was started: " << output;
  }
}

}  // namespace
