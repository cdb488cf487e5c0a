// coordinator: reads a scene, launches or connects fluid_server and dem_server, runs the
// coupling loop and writes the output (DESIGN.md section 5).
//   coordinator run [SCENE] [--out DIR] [--transport ipc|inproc] [--fluid EP] [--dem EP]
//                   [--dem-command "CMD {endpoint}"] [--fluid-command "CMD {endpoint}"] [--timeout S]
//                   [--checkpoint-every N] [--coupling auto|hub|direct]
//   coordinator resume DIR [--transport ...] [--timeout S] [--checkpoint-every N] [--quiet] ...
//   coordinator check [SCENE]
// Without SCENE the embedded default scene (scenes/default.pbtxt) is used.
#include <CLI/CLI.hpp>

#include <cstdlib>
#include <iostream>

#include "launch.hpp"
#include "run.hpp"
#include "scene.hpp"
#include "stability.hpp"

namespace {

coord::CouplingPath coupling_path(const std::string& name) {
  return name == "hub" ? coord::CouplingPath::kHub : name == "direct" ? coord::CouplingPath::kDirect : coord::CouplingPath::kAuto;
}

}  // namespace

int main(int argc, char** argv) {
  // Idle OpenMP threads must not spin (over inproc they share this process with the DEM server
  // and the coordinator), and the coordinator's short bursts get a short time slice (launch.hpp).
  coord::prepare_coordinator_process(argv);
  CLI::App app{"lbmdem coordinator: LBM-IMB-DEM coupling of fluid_server and dem_server"};
  app.require_subcommand(1);
  std::string scene_path;
  coord::RunOptions options;
  std::string out_dir = "out", transport = "ipc", coupling = "auto";
  double timeout = 0;
  bool quiet = false;

  std::int64_t checkpoint_every = -1;
  // The server and transport options `run` and `resume` share.
  auto add_server_options = [&](CLI::App* sub) {
    sub->add_option("--transport", transport,
                    "how to start the servers: ipc or tcp (child processes; tcp on the loopback interface) or "
                    "inproc (threads)")
        ->check(CLI::IsMember({"ipc", "inproc", "tcp"}))
        ->capture_default_str();
    sub->add_option("--fluid", options.fluid_endpoint, "connect to a fluid server already running at this endpoint");
    sub->add_option("--dem", options.dem_endpoint, "connect to a DEM server already running at this endpoint");
    sub->add_option("--dem-command", options.dem_command,
                    "start this DEM process instead of dem_server; {endpoint} is replaced by its endpoint");
    sub->add_option("--fluid-command", options.fluid_command,
                    "start this fluid process instead of fluid_server; {endpoint} is replaced by its endpoint");
    sub->add_option("--timeout", timeout, "seconds to wait for any server reply (overrides time.server_timeout)")
        ->check(CLI::Range(coord::kShortestServerTimeout, coord::kLongestServerTimeout));
    sub->add_option("--coupling", coupling,
                    "with fluid and particles: hub (every message through the coordinator), direct (the fluid "
                    "server exchanges loads and states with the DEM server itself between events) or auto "
                    "(direct where the fluid server offers it and can reach the DEM server)")
        ->check(CLI::IsMember({"auto", "hub", "direct"}))
        ->capture_default_str();
    sub->add_flag("--quiet", quiet, "no progress lines");
  };

  auto* run = app.add_subcommand("run", "run a scene and write DIR/run.h5, run.xdmf, series.csv, summary.json");
  run->add_option("scene", scene_path, "scene file (protobuf text format); default: the embedded default scene");
  run->add_option("--out", out_dir, "output directory")->capture_default_str();
  add_server_options(run);
  run->add_option("--checkpoint-every", checkpoint_every,
                  "write the complete state to DIR/checkpoint.pb every N coupling steps (atomically replaced)")
      ->check(CLI::PositiveNumber);

  std::string resume_dir;
  auto* resume = app.add_subcommand("resume", "continue the run in DIR from DIR/checkpoint.pb");
  resume->add_option("dir", resume_dir, "run directory holding checkpoint.pb")->required();
  add_server_options(resume);
  resume->add_option("--checkpoint-every", checkpoint_every,
                     "checkpoint interval from here on (default: the one the run was started with)")
      ->check(CLI::PositiveNumber);

  auto* check = app.add_subcommand("check", "validate a scene and print the derived lattice parameters");
  check->add_option("scene", scene_path, "scene file; default: the embedded default scene");

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : coord::kExitBadInput;
  }
  try {
    if (resume->parsed()) {
      coord::ResolvedScene scene;
      std::int64_t saved_every = 0;
      options.resume = coord::read_checkpoint(resume_dir, scene, &saved_every);
      options.checkpoint_every = checkpoint_every > 0 ? checkpoint_every : saved_every;
      options.out_dir = resume_dir;
      options.transport = transport == "inproc" ? coord::Transport::kInproc
                        : transport == "tcp"  ? coord::Transport::kTcp
                                              : coord::Transport::kIpc;
      if (timeout > 0) options.timeout = timeout;
      options.progress = !quiet;
      options.coupling = coupling_path(coupling);
      return coord::run_scene(scene, options, std::cerr);
    }
    const coord::ResolvedScene scene = scene_path.empty()
                                           ? coord::parse_scene(coord::embedded_default_scene(), "<embedded default>")
                                           : coord::load_scene_file(scene_path);
    if (check->parsed()) {
      coord::print_check(scene, std::cout);
      // The set-up against the measured stability map (data/stability_map.csv, compiled in).
      for (const auto& w : coord::stability_warnings(scene)) std::cout << "warning: " << w << "\n";
      return coord::kExitDone;
    }
    options.out_dir = out_dir;
    options.transport = transport == "inproc" ? coord::Transport::kInproc
                        : transport == "tcp"  ? coord::Transport::kTcp
                                              : coord::Transport::kIpc;
    if (timeout > 0) options.timeout = timeout;
    options.progress = !quiet;
    options.coupling = coupling_path(coupling);
    if (checkpoint_every > 0) options.checkpoint_every = checkpoint_every;
    for (const auto& w : scene.warnings) std::cerr << "warning: " << w << "\n";
    for (const auto& w : coord::stability_warnings(scene)) std::cerr << "warning: " << w << "\n";
    return coord::run_scene(scene, options, std::cerr);
  } catch (const coord::InputError& e) {
    std::cerr << "error: " << e.what() << "\n";
    return coord::kExitBadInput;
  }
}
