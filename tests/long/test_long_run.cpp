// Long runs (issue 6 part 7): a 100 000-step coupled duct flow (fluid, adhesive particles, every
// step a round trip to both servers over ipc) keeps a flat memory footprint. The coordinator
// logs each process's resident memory at the first report step and at the end.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <chrono>
#include <fstream>
#include <regex>
#include <thread>

#include "process_helpers.hpp"

namespace {

using namespace std::chrono_literals;

const std::string kLongDuct = std::string("name: \"100000-step adhesive duct (memory)\"\n") + it::kAdhesiveDuctBody +
                              "time { steps: 100000 }\n"
                              "output { field_interval: 20000 particle_interval: 10000 report_interval: 1000 }\n";

TEST(LongRun, HundredThousandCoupledStepsKeepAFlatMemoryFootprint) {
  const auto dir = it::out_dir("long_memory");
  std::filesystem::create_directories(dir);
  std::ofstream(dir / "scene.pbtxt") << kLongDuct;
  it::Proc c =
      it::start_coordinator({"run", (dir / "scene.pbtxt").string(), "--out", (dir / "out").string(), "--quiet"});
  int status = 0;
  const auto t0 = std::chrono::steady_clock::now();
  while (waitpid(c.pid, &status, WNOHANG) == 0 && std::chrono::steady_clock::now() - t0 < 1800s) {
    c.read_some();
    std::this_thread::sleep_for(100ms);
  }
  c.read_some();
  ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << c.err;
  const std::regex line(
      "memory at step ([0-9]+): coordinator ([0-9.]+) MiB, fluid_server ([0-9.]+) MiB, "
      "dem_server ([0-9.]+) MiB");
  std::vector<std::array<double, 4>> samples;
  for (std::sregex_iterator it(c.err.begin(), c.err.end(), line), end; it != end; ++it)
    samples.push_back({std::stod((*it)[1]), std::stod((*it)[2]), std::stod((*it)[3]), std::stod((*it)[4])});
  ASSERT_EQ(samples.size(), 2u) << c.err;
  EXPECT_EQ(samples[0][0], 1000);
  EXPECT_EQ(samples[1][0], 100000);
  const char* who[4] = {"", "coordinator", "fluid_server", "dem_server"};
  for (int k = 1; k < 4; ++k) {
    std::printf("%-12s %7.1f MiB at step 1000, %7.1f MiB at step 100000\n", who[k], samples[0][k], samples[1][k]);
    // Flat: 99 000 more round trips may add no more than 2 MiB. The coordinator legitimately
    // grows by the HDF5 metadata and run.xdmf text of the 15 frames written after the first
    // sample (a few kB each); a leak of one small allocation per step (100 000 steps) would
    // exceed the bound by far.
    EXPECT_LT(samples[1][k] - samples[0][k], 2.0) << who[k] << "\n" << c.err;
  }
  close(c.err_fd);
  std::filesystem::remove_all(dir);
}

}  // namespace
