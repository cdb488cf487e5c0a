// Helpers of the integration tests that run scenes through coord::run_scene in this process
// (inproc transport): the options of a quiet run, and the resume of a copy of a finished run.
#pragma once

#include <gtest/gtest.h>

#include <filesystem>
#include <sstream>
#include <string>

#include "checkpoint.hpp"
#include "run.hpp"
#include "scene.hpp"

namespace it {

// Options of a quiet run over inproc into `out`.
inline coord::RunOptions inproc(const std::filesystem::path& out) {
  coord::RunOptions opt;
  opt.transport = coord::Transport::kInproc;
  opt.out_dir = out;
  opt.progress = false;
  return opt;
}

// Copies the run directory `ref` (a run that wrote a checkpoint) to `again` and resumes it there
// from its checkpoint; returns the resumed run's log (a failure of the test if it did not end 0).
inline std::string resume_a_copy(const std::filesystem::path& ref, const std::filesystem::path& again) {
  std::filesystem::copy(ref, again, std::filesystem::copy_options::recursive);
  coord::ResolvedScene scene;
  coord::RunOptions opt = inproc(again);
  opt.resume = coord::read_checkpoint(again, scene, &opt.checkpoint_every);
  std::ostringstream log;
  EXPECT_EQ(coord::run_scene(scene, opt, log), 0) << log.str();
  return log.str();
}

}  // namespace it
