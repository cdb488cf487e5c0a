// coordinator: reads a scene, launches or connects fluid_server and dem_server, runs the
// coupling loop and writes the output (DESIGN.md section 5).
//   coordinator run [SCENE] [--out DIR] [--transport ipc|inproc|tcp] [--fluid EP] [--dem EP]
//                   [--dem-command "CMD {endpoint}"] [--fluid-command "CMD {endpoint}"] [--timeout S]
//                   [--checkpoint-every N] [--coupling auto|hub|direct] [--quiet]
//   coordinator resume DIR [--transport ...] [--timeout S] [--checkpoint-every N] [--quiet] ...
//   coordinator check [SCENE]
// Without SCENE the embedded default scene (scenes/default.pbtxt) is used.
#include <csignal>
#include <iostream>

#include "command_line.hpp"
#include "launch.hpp"
#include "run.hpp"
#include "scene.hpp"
#include "stability.hpp"

int main(int argc, char** argv) {
  // Idle OpenMP threads must not spin (over inproc they share this process with the DEM server
  // and the coordinator), and the coordinator's short bursts get a short time slice (launch.hpp).
  coord::prepare_coordinator_process(argv);
  // A closed stderr (`coordinator run ... 2>&1 | head`) must not end the run: the messages are
  // lost, the output files are still written (the servers get the default back, launch.cpp).
  signal(SIGPIPE, SIG_IGN);
  coord::Command cmd = coord::parse_command_line(argc, argv, std::cout, std::cerr);
  using Verb = coord::Command::Verb;
  if (cmd.verb == Verb::kExit) return cmd.exit_code;
  try {
    coord::RunOptions& options = cmd.options;
    if (cmd.verb == Verb::kResume) {
      coord::ResolvedScene scene;
      std::int64_t saved_every = 0;
      options.resume = coord::read_checkpoint(cmd.resume_dir, scene, &saved_every);
      options.checkpoint_every = cmd.checkpoint_every > 0 ? cmd.checkpoint_every : saved_every;
      return coord::run_scene(scene, options, std::cerr);
    }
    const coord::ResolvedScene scene = cmd.scene_path.empty()
                                           ? coord::parse_scene(coord::embedded_default_scene(), "<embedded default>")
                                           : coord::load_scene_file(cmd.scene_path);
    if (cmd.verb == Verb::kCheck) {
      coord::print_check(scene, std::cout);
      // The set-up against the measured stability map (data/stability_map.csv, compiled in): a
      // warning near a point that went wrong, a note otherwise.
      for (const auto& line : coord::stability_map_lines(scene)) std::cout << line.prefix() << line.text << "\n";
      return coord::kExitDone;
    }
    if (cmd.checkpoint_every > 0) options.checkpoint_every = cmd.checkpoint_every;
    for (const auto& w : scene.warnings) std::cerr << "warning: " << w << "\n";
    for (const auto& line : coord::stability_map_lines(scene)) std::cerr << line.prefix() << line.text << "\n";
    return coord::run_scene(scene, options, std::cerr);
  } catch (const coord::InputError& e) {
    std::cerr << "error: " << e.what() << "\n";
    return coord::kExitBadInput;
  }
}
