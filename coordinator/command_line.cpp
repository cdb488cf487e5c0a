#include "command_line.hpp"

#include <CLI/CLI.hpp>

#include <cmath>
#include <iostream>
#include <sstream>

namespace coord {

namespace {

CouplingPath coupling_path(const std::string& name) {
  return name == "hub" ? CouplingPath::kHub : name == "direct" ? CouplingPath::kDirect : CouplingPath::kAuto;
}

Transport transport_of(const std::string& name) {
  return name == "inproc" ? Transport::kInproc : name == "tcp" ? Transport::kTcp : Transport::kIpc;
}

// A value that must be given non-empty when the option is given at all.
CLI::Validator non_empty(const std::string& what) {
  return CLI::Validator([what](std::string& v) { return v.empty() ? what + " must not be empty" : std::string(); },
                        "NON-EMPTY");
}

// A whole number of coupling steps, at least 1.
const CLI::Validator kSteps(
    [](std::string& v) {
      std::istringstream in(v);
      long long n = 0;
      char rest = 0;
      if (!(in >> n) || in >> rest || n < 1) return "must be a whole number of coupling steps >= 1, got '" + v + "'";
      return std::string();
    },
    "STEPS >= 1");

// Seconds in [kShortestServerTimeout, kLongestServerTimeout]; NaN is not in it.
const CLI::Validator kTimeout(
    [](std::string& v) {
      char* end = nullptr;
      const double t = std::strtod(v.c_str(), &end);
      if (end == v.c_str() || *end != '\0' || !std::isfinite(t) || t < kShortestServerTimeout ||
          t > kLongestServerTimeout) {
        std::ostringstream m;
        m << "must be a number of seconds in [" << kShortestServerTimeout << ", " << kLongestServerTimeout << "], got '"
          << v << "'";
        return m.str();
      }
      return std::string();
    },
    "SECONDS");

}  // namespace

Command parse_command_line(int argc, const char* const* argv, std::ostream& out, std::ostream& err) {
  CLI::App app{"lbmdem coordinator: LBM-IMB-DEM coupling of fluid_server and dem_server"};
  app.require_subcommand(1);
  Command cmd;
  RunOptions& o = cmd.options;
  std::string out_dir = "out", transport = "ipc", coupling = "auto";
  double timeout = 0;
  bool quiet = false;
  // The server and transport options `run` and `resume` share.
  auto add_server_options = [&](CLI::App* sub) {
    sub->add_option("--transport", transport,
                    "how to start the servers: ipc or tcp (child processes; tcp on the loopback interface) or "
                    "inproc (threads)")
        ->check(CLI::IsMember({"ipc", "inproc", "tcp"}))
        ->capture_default_str();
    sub->add_option("--fluid", o.fluid_endpoint, "connect to a fluid server already running at this endpoint")
        ->check(non_empty("the endpoint"));
    sub->add_option("--dem", o.dem_endpoint, "connect to a DEM server already running at this endpoint")
        ->check(non_empty("the endpoint"));
    sub->add_option("--dem-command", o.dem_command,
                    "start this DEM process instead of dem_server; {endpoint} is replaced by its endpoint")
        ->check(non_empty("the command"));
    sub->add_option("--fluid-command", o.fluid_command,
                    "start this fluid process instead of fluid_server; {endpoint} is replaced by its endpoint")
        ->check(non_empty("the command"));
    sub->add_option("--timeout", timeout, "seconds to wait for any server reply (overrides time.server_timeout)")
        ->check(kTimeout);
    sub->add_option("--coupling", coupling,
                    "with fluid and particles: hub (every message through the coordinator), direct (the fluid "
                    "server exchanges loads and states with the DEM server itself between events) or auto "
                    "(direct where the fluid server offers it and can reach the DEM server)")
        ->check(CLI::IsMember({"auto", "hub", "direct"}))
        ->capture_default_str();
    sub->add_flag("--quiet", quiet, "no progress lines");
  };

  auto* run = app.add_subcommand("run", "run a scene and write DIR/run.h5, run.xdmf, series.csv, summary.json");
  run->add_option("scene", cmd.scene_path, "scene file (protobuf text format); default: the embedded default scene")
      ->check(non_empty("the scene file name"));
  run->add_option("--out", out_dir, "output directory")->capture_default_str()->check(non_empty("the directory"));
  add_server_options(run);
  run->add_option("--checkpoint-every", cmd.checkpoint_every,
                  "write the complete state to DIR/checkpoint.pb every N coupling steps (atomically replaced)")
      ->check(kSteps);

  auto* resume = app.add_subcommand("resume", "continue the run in DIR from DIR/checkpoint.pb");
  resume->add_option("dir", cmd.resume_dir, "run directory holding checkpoint.pb")
      ->required()
      ->check(non_empty("the run directory"));
  add_server_options(resume);
  resume
      ->add_option("--checkpoint-every", cmd.checkpoint_every,
                   "checkpoint interval from here on (default: the one the run was started with)")
      ->check(kSteps);

  auto* check = app.add_subcommand("check", "validate a scene and print the derived lattice parameters");
  check->add_option("scene", cmd.scene_path, "scene file; default: the embedded default scene")
      ->check(non_empty("the scene file name"));

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    cmd.verb = Command::Verb::kExit;
    cmd.exit_code = app.exit(e, out, err) == 0 ? kExitDone : kExitBadInput;
    return cmd;
  }
  cmd.verb = resume->parsed() ? Command::Verb::kResume : check->parsed() ? Command::Verb::kCheck : Command::Verb::kRun;
  o.out_dir = cmd.verb == Command::Verb::kResume ? cmd.resume_dir : out_dir;
  o.transport = transport_of(transport);
  if (timeout > 0) o.timeout = timeout;
  o.progress = !quiet;
  o.coupling = coupling_path(coupling);
  return cmd;
}

}  // namespace coord
