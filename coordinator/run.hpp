// The coordinator's run: launch or connect the servers, the coupling loop of DESIGN.md
// section 3, output, progress and fault handling. Returns the process exit code
// (0 done, 2 bad input, 3 a server failed or timed out, 4 numerically unstable, 130 interrupted).
#pragma once

#include <cstdint>
#include <filesystem>
#include <iosfwd>
#include <memory>
#include <optional>
#include <string>

#include "scene.hpp"

namespace coord {

enum ExitCode : int {
  kExitDone = 0,
  kExitBadInput = 2,
  kExitServerFailed = 3,
  kExitUnstable = 4,
  kExitOutputFailed = 5,  // the output could not be written (disk full, permissions) during the run
  kExitInterrupted = 130,
};

// How the coordinator reaches servers it starts: child processes over ipc:// (default) or over
// tcp:// on the loopback interface, or threads of its own process over inproc://.
enum class Transport { kIpc, kInproc, kTcp };

// How a coupling step's messages go when the scene has fluid and particles. kHub: through the
// coordinator, four messages per step (DESIGN.md section 3). kDirect: the coordinator sends the
// fluid server the steps up to its next event (output, report, checkpoint, check) and the fluid
// server exchanges loads and states with the DEM server itself, two messages per step, with the
// same checks and the same bits (docs/coupling-paths.md). kAuto: direct where the fluid
// server offers it (capability dem_client) and can reach the DEM server's endpoint, else hub.
enum class CouplingPath { kAuto, kHub, kDirect };

struct ResumePoint;  // a checkpoint read back (checkpoint.hpp)

struct RunOptions {
  std::filesystem::path out_dir = "out";
  Transport transport = Transport::kIpc;
  std::string fluid_endpoint;     // connect to a running fluid server instead of starting one
  std::string dem_endpoint;       // connect to a running DEM server instead of starting one
  std::string dem_command;        // start this DEM process; "{endpoint}" is replaced by the endpoint
  std::string fluid_command;      // same for the fluid process
  std::optional<double> timeout;  // seconds; overrides the scene's time.server_timeout
  CouplingPath coupling = CouplingPath::kAuto;
  // Direct path: the fluid server answers after the first step that ends this long after the
  // request (so that its reply comes within one DEM timeout + this + one step); 0: after every step.
  double direct_batch_seconds = 0.5;
  std::string server_dir;  // where fluid_server and dem_server live; default: beside coordinator
  bool progress = true;    // progress lines on stderr
  // Every this many coupling steps (0: never) the complete state of both servers and of the
  // coordinator is written to out_dir/checkpoint.pb, replacing the previous one atomically.
  std::int64_t checkpoint_every = 0;
  // Set by read_checkpoint(): continue the run in out_dir from its checkpoint.
  std::shared_ptr<const ResumePoint> resume;
};

// The checkpoint file of a run directory.
std::filesystem::path checkpoint_path(const std::filesystem::path& run_dir);

// Reads run_dir/checkpoint.pb for `coordinator resume`: the scene (from the text saved in the
// checkpoint), and the resume point to put in RunOptions::resume. Throws InputError naming the
// file when it is missing, truncated or not a checkpoint. Sets *checkpoint_every to the interval
// the run was started with.
std::shared_ptr<const ResumePoint> read_checkpoint(const std::filesystem::path& run_dir, ResolvedScene& scene,
                                                   std::int64_t* checkpoint_every);

int run_scene(const ResolvedScene& scene, const RunOptions& options, std::ostream& log);

}  // namespace coord
