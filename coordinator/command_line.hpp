// The coordinator's command line (DESIGN.md section 5): run, resume, check, their options, and
// the checks of each value as given (an option given empty, a NaN, a count of zero are bad
// input, exit 2, never a silent default).
#pragma once

#include <cstdint>
#include <iosfwd>
#include <string>

#include "run.hpp"

namespace coord {

struct Command {
  enum class Verb { kRun, kResume, kCheck, kExit } verb = Verb::kExit;
  int exit_code = 0;                   // kExit: the code to end with (help: 0, bad input: 2)
  std::string scene_path;              // run, check: empty for the embedded default scene
  std::string resume_dir;              // resume
  std::int64_t checkpoint_every = -1;  // -1: not given
  RunOptions options;                  // run, resume (checkpoint_every and resume are set later)
};

// Parses argv (nothing runs, nothing is read but argv). Help and errors go to out and err.
Command parse_command_line(int argc, const char* const* argv, std::ostream& out, std::ostream& err);

}  // namespace coord
