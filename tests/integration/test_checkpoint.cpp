// Checkpoint and restart (issue 6 part 3): a run killed with -9 and resumed from its checkpoint
// writes the same run.h5 frames, bit for bit, as the run that was never interrupted; a kill
// during a checkpoint write leaves the previous checkpoint intact; bad checkpoints are refused.
#include <gtest/gtest.h>
#include <hdf5.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <thread>

#include "checkpoint.pb.h"
#include "process_helpers.hpp"
#include "run.hpp"
#include "scene.hpp"

namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;
using it::expect_same_frames;

// The shared adhesive duct (process_helpers.hpp): its checkpoint carries pair and wall springs,
// JKR warm starts and the fluid's populations.
const std::string kAdhesiveDuct = std::string("name: \"checkpointed adhesive duct\"\n") + it::kAdhesiveDuctBody +
                                  "time { steps: 300 }\n"
                                  "output { field_interval: 60 particle_interval: 30 report_interval: 30 }\n";

const char* kFluidOnly = R"(name: "checkpointed duct"
domain { size { x: 8e-6 y: 12e-6 z: 12e-6 } periodic_x: true }
fluid { density: 1000 kinematic_viscosity: 1e-6 dx: 1e-6 tau: 0.8 pressure_gradient { x: 1e7 } precision: FLOAT }
time { steps: 400 }
output { field_interval: 50 report_interval: 100 }
)";

int wait_exit(pid_t pid, std::chrono::seconds limit) {
  const auto t0 = std::chrono::steady_clock::now();
  int status = 0;
  while (waitpid(pid, &status, WNOHANG) == 0) {
    if (std::chrono::steady_clock::now() - t0 > limit) {
      kill(pid, SIGKILL);
      waitpid(pid, &status, 0);
      return -1;
    }
    std::this_thread::sleep_for(10ms);
  }
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

TEST(Checkpoint, KilledDuringACheckpointWriteAndResumedIsBitIdentical) {
  const fs::path dir = it::out_dir("ckpt");
  fs::create_directories(dir);
  const fs::path scene = dir / "scene.pbtxt";
  std::ofstream(scene) << kAdhesiveDuct;
  // The uninterrupted reference (same binaries, over ipc).
  it::Proc ref = it::start_coordinator(
      {"run", scene.string(), "--out", (dir / "ref").string(), "--quiet", "--checkpoint-every", "50"});
  ASSERT_EQ(wait_exit(ref.pid, 120s), 0);
  // The same run, each checkpoint write stalled half-way (test hook) so that the kill lands in
  // the write of the second checkpoint: the first (step 50) must survive it.
  const fs::path run = dir / "run";
  it::Proc c = it::start_coordinator(
      {"run", scene.string(), "--out", run.string(), "--quiet", "--checkpoint-every", "50", "--timeout", "30"},
      {{"LBMDEM_TEST_CHECKPOINT_STALL_MS", "1500"}});
  const auto deadline = std::chrono::steady_clock::now() + 60s;
  bool in_second_write = false;
  while (std::chrono::steady_clock::now() < deadline && !in_second_write) {
    c.read_some();
    in_second_write = c.err.find("checkpoint at step 50") != std::string::npos &&
                      fs::exists(run / "checkpoint.pb.tmp");
    std::this_thread::sleep_for(20ms);
  }
  ASSERT_TRUE(in_second_write) << c.err;
  ASSERT_EQ(kill(c.pid, SIGKILL), 0);
  wait_exit(c.pid, 10s);
  close(c.err_fd);
  ASSERT_TRUE(fs::exists(run / "checkpoint.pb"));
  coord::ResolvedScene resumed_scene;
  std::int64_t every = 0;
  ASSERT_NO_THROW(coord::read_checkpoint(run, resumed_scene, &every));
  EXPECT_EQ(every, 50);
  {  // what the surviving checkpoint holds: step 50, a bonded pair and a wall contact
    std::ifstream in(run / "checkpoint.pb", std::ios::binary);
    lbmdem::checkpoint::Checkpoint ck;
    ASSERT_TRUE(ck.ParseFromIstream(&in));
    EXPECT_EQ(ck.coordinator().step(), 50);
    lbmdem::checkpoint::DemState dem;
    ASSERT_TRUE(dem.ParseFromString(ck.dem()));
    EXPECT_EQ(dem.substep_count(), 50 * 100);
    EXPECT_GE(dem.pair_owner_size(), 1);
    EXPECT_GE(dem.wall_particle_size(), 1);
    lbmdem::checkpoint::FluidState fluid;
    ASSERT_TRUE(fluid.ParseFromString(ck.fluid()));
    EXPECT_EQ(fluid.populations().size(), 19u * 24 * 16 * 16 * sizeof(double));
  }
  // The frames written after step 50 (up to 100) are in the killed run's file; resume drops and
  // rewrites them.
  EXPECT_FALSE(it::h5_groups(run / "run.h5", "/particles").empty());
  it::Proc r = it::start_coordinator({"resume", run.string(), "--quiet"});
  const int code = wait_exit(r.pid, 120s);
  r.read_some();
  close(r.err_fd);
  ASSERT_EQ(code, 0) << r.err;
  EXPECT_NE(r.err.find("resumed at step 50 of 300"), std::string::npos) << r.err;
  expect_same_frames(dir / "ref" / "run.h5", run / "run.h5");
  // series.csv: one row per report step, none lost, none twice.
  std::ifstream series(run / "series.csv");
  std::string line;
  int rows = -1;
  while (std::getline(series, line)) ++rows;
  EXPECT_EQ(rows, 300 / 30);
  EXPECT_NE(it::slurp(run / "summary.json").find("\"done\""), std::string::npos);
  close(ref.err_fd);
  fs::remove_all(dir);
}

TEST(Checkpoint, FluidOnlyRunResumedInprocIsBitIdentical) {
  const auto scene = coord::parse_scene(kFluidOnly, "duct.pbtxt");
  coord::RunOptions opt;
  opt.transport = coord::Transport::kInproc;
  opt.progress = false;
  opt.checkpoint_every = 150;  // not a multiple of the output interval: an extra event
  const fs::path dir = it::out_dir("ckpt_fluid");
  opt.out_dir = dir / "ref";
  std::ostringstream log;
  ASSERT_EQ(coord::run_scene(scene, opt, log), 0) << log.str();
  // The finished run's last checkpoint is at step 300: resume a copy from there.
  fs::copy(dir / "ref", dir / "again", fs::copy_options::recursive);
  coord::ResolvedScene again;
  coord::RunOptions ropt;
  ropt.transport = coord::Transport::kInproc;
  ropt.progress = false;
  ropt.resume = coord::read_checkpoint(dir / "again", again, &ropt.checkpoint_every);
  ropt.out_dir = dir / "again";
  std::ostringstream rlog;
  ASSERT_EQ(coord::run_scene(again, ropt, rlog), 0) << rlog.str();
  EXPECT_NE(rlog.str().find("resumed at step 300 of 400"), std::string::npos) << rlog.str();
  expect_same_frames(dir / "ref" / "run.h5", dir / "again" / "run.h5");
  fs::remove_all(dir);
}

TEST(Checkpoint, MissingOrDamagedCheckpointIsRefusedWithExit2) {
  const fs::path dir = it::out_dir("ckpt_bad");
  fs::create_directories(dir);
  {
    it::Proc p = it::start_coordinator({"resume", dir.string()});
    const int code = wait_exit(p.pid, 30s);
    p.read_some();
    close(p.err_fd);
    EXPECT_EQ(code, 2);
    EXPECT_NE(p.err.find("checkpoint.pb: no checkpoint"), std::string::npos) << p.err;
  }
  std::ofstream(dir / "checkpoint.pb") << "this is not a checkpoint";
  {
    it::Proc p = it::start_coordinator({"resume", dir.string()});
    const int code = wait_exit(p.pid, 30s);
    p.read_some();
    close(p.err_fd);
    EXPECT_EQ(code, 2);
    EXPECT_NE(p.err.find("not a readable checkpoint"), std::string::npos) << p.err;
  }
  fs::remove_all(dir);
}

}  // namespace
