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
#include <functional>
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
    in_second_write = c.err.find("checkpoint at step 50") != std::string::npos && fs::exists(run / "checkpoint.pb.tmp");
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

// A checkpoint is checked whole before anything in its directory changes (issue 24 class 7): one
// flipped byte in the populations, a file cut short, one copied from another scene's run and
// a directory in its place are each refused with exit 2, and the finished run's frames, series
// and summary stay as they were.
TEST(Checkpoint, DamagedForeignOrCutCheckpointsAreRefusedLeavingTheRunIntact) {
  const fs::path dir = it::out_dir("ckpt_integrity");
  const auto scene = coord::parse_scene(kFluidOnly, "duct.pbtxt");
  std::string other_text = kFluidOnly;
  other_text.replace(other_text.find("x: 8e-6"), 7, "x: 9e-6");
  const auto other = coord::parse_scene(other_text, "other.pbtxt");
  auto run = [&](const coord::ResolvedScene& s, const fs::path& out) {
    coord::RunOptions opt;
    opt.transport = coord::Transport::kInproc;
    opt.progress = false;
    opt.checkpoint_every = 150;
    opt.out_dir = out;
    std::ostringstream log;
    ASSERT_EQ(coord::run_scene(s, opt, log), 0) << log.str();
  };
  run(scene, dir / "ref");
  run(other, dir / "other");
  const std::string ckpt = it::slurp_binary(dir / "ref" / "checkpoint.pb");
  ASSERT_GT(ckpt.size(), 1000u);
  auto damaged = [&](const std::string& tag, const std::function<void(const fs::path&)>& harm) {
    const fs::path d = dir / tag;
    fs::copy(dir / "ref", d, fs::copy_options::recursive);
    harm(d / "checkpoint.pb");
    const auto before = std::make_pair(it::slurp_binary(d / "run.h5"), it::slurp(d / "series.csv"));
    const std::string summary = it::slurp(d / "summary.json");
    it::Proc p = it::start_coordinator({"resume", d.string(), "--quiet"});
    const int code = wait_exit(p.pid, 30s);
    p.read_some();
    close(p.err_fd);
    EXPECT_EQ(code, 2) << tag << ": " << p.err;
    EXPECT_NE(p.err.find("checkpoint.pb"), std::string::npos) << tag << ": " << p.err;
    EXPECT_TRUE(it::slurp_binary(d / "run.h5") == before.first) << tag << ": run.h5 changed";
    EXPECT_EQ(it::slurp(d / "series.csv"), before.second) << tag;
    EXPECT_EQ(it::slurp(d / "summary.json"), summary) << tag;
    return p.err;
  };
  // One bit of a population (the middle of the file lies in the fluid's populations).
  EXPECT_NE(damaged("flipped",
                    [&](const fs::path& f) {
                      std::string b = ckpt;
                      b[b.size() / 2] ^= 1;
                      std::ofstream(f, std::ios::binary) << b;
                    })
                .find("checksum"),
            std::string::npos);
  // Cut after the coordinator's part and the fluid's (a valid protobuf message still).
  lbmdem::checkpoint::Checkpoint whole;
  ASSERT_TRUE(whole.ParseFromString(ckpt));
  EXPECT_NE(damaged("cut",
                    [&](const fs::path& f) {
                      lbmdem::checkpoint::Checkpoint part = whole;
                      part.clear_fluid();
                      part.clear_checksum();
                      std::string b;
                      part.SerializeToString(&b);
                      std::ofstream(f, std::ios::binary) << b;
                    })
                .find("checksum"),
            std::string::npos);
  EXPECT_NE(damaged("foreign",
                    [&](const fs::path& f) {
                      fs::copy_file(dir / "other" / "checkpoint.pb", f, fs::copy_options::overwrite_existing);
                    })
                .find("another run"),
            std::string::npos);
  EXPECT_NE(damaged("directory",
                    [&](const fs::path& f) {
                      fs::remove(f);
                      fs::create_directory(f);
                    })
                .find("not a file"),
            std::string::npos);
  fs::remove_all(dir);
}

// Two runs on one --out (issue 24 class 8): the second is refused with exit 2 before it writes
// anything, and the first finishes with a readable run.h5.
TEST(Checkpoint, ASecondRunOnTheSameDirectoryIsRefused) {
  const fs::path dir = it::out_dir("two_runs");
  fs::create_directories(dir);
  const fs::path scene = dir / "scene.pbtxt";
  std::string text = kFluidOnly;
  text.replace(text.find("steps: 400"), 10, "steps: 100000000");
  // Frames rare: the output estimate of 1e8 steps must fit the disk (the run is stopped early).
  text.replace(text.find("field_interval: 50"), 18, "field_interval: 10000000");
  std::ofstream(scene) << text;
  it::Proc first = it::start_coordinator({"run", scene.string(), "--out", (dir / "out").string()});
  const auto deadline = std::chrono::steady_clock::now() + 30s;
  while (std::chrono::steady_clock::now() < deadline && first.err.find("step ") == std::string::npos) {
    first.read_some();
    std::this_thread::sleep_for(20ms);
  }
  ASSERT_NE(first.err.find("step "), std::string::npos) << first.err;
  it::Proc second = it::start_coordinator({"run", scene.string(), "--out", (dir / "out").string(), "--quiet"});
  const int code = wait_exit(second.pid, 30s);
  second.read_some();
  close(second.err_fd);
  EXPECT_EQ(code, 2) << second.err;
  EXPECT_NE(second.err.find("another run is writing there"), std::string::npos) << second.err;
  kill(first.pid, SIGTERM);
  EXPECT_EQ(wait_exit(first.pid, 30s), 130);
  close(first.err_fd);
  EXPECT_FALSE(it::h5_groups(dir / "out" / "run.h5", "/fields").empty());
  EXPECT_NE(it::h5_groups(dir / "out" / "run.h5", "/fields").front(), "<unreadable>");
  EXPECT_NE(it::slurp(dir / "out" / "summary.json").find("interrupted"), std::string::npos);
  fs::remove_all(dir);
}

}  // namespace
