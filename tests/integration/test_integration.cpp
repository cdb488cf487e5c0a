// All three parts through the public protocol only: the coordinator with fluid_server and
// dem_server over inproc (and over ipc as child processes for the kill -9 faults).
#include <gtest/gtest.h>
#include <fcntl.h>
#include <hdf5.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <thread>

#include "dem_service.hpp"
#include "fluid_service.hpp"
#include "run.hpp"
#include "scene.hpp"
#include "process_helpers.hpp"
#include "transport.hpp"

namespace {

using it::alive;
using it::h5_groups;
using it::out_dir;
using it::Proc;
using it::slurp;
using it::start_coordinator;

namespace pb = lbmdem::pb;
namespace fs = std::filesystem;
using namespace std::chrono_literals;

const char* kSmallDuct = R"(name: "small duct"
domain { size { x: 8e-6 y: 12e-6 z: 12e-6 } periodic_x: true }
fluid { density: 1000 kinematic_viscosity: 1e-6 dx: 1e-6 tau: 0.8 pressure_gradient { x: 1e7 } }
time { steps: 400 }
output { field_interval: 200 report_interval: 50 }
)";

// Spheres falling in a closed box of air-free space (no fluid): a DEM-only scene.
const char* kDemBox = R"(name: "dem box"
domain { size { x: 4e-3 y: 4e-3 z: 4e-3 } }
gravity { z: -9.81 }
time { steps: 200 dt: 1e-4 }
particles {
  normal_stiffness: 200 restitution: 0.5 friction: 0.3
  particle { radius: 2e-4 density: 2500 position { x: 1e-3 y: 1e-3 z: 1e-3 } }
  particle { radius: 2e-4 density: 2500 position { x: 2e-3 y: 2e-3 z: 2e-3 } velocity { x: 0.01 } }
  particle { radius: 2e-4 density: 2500 position { x: 3e-3 y: 3e-3 z: 3e-3 } }
}
output { particle_interval: 50 report_interval: 50 }
)";

TEST(Integration, DuctFlowOverInproc) {
  const auto scene = coord::parse_scene(kSmallDuct, "small.pbtxt");
  coord::RunOptions opt;
  opt.transport = coord::Transport::kInproc;
  opt.out_dir = out_dir("duct");
  opt.progress = false;
  std::ostringstream log;
  ASSERT_EQ(coord::run_scene(scene, opt, log), 0) << log.str();
  EXPECT_EQ(log.str().find("dem_server"), std::string::npos) << "no DEM server for a particle-free scene";
  const auto groups = h5_groups(opt.out_dir / "run.h5", "/fields");
  EXPECT_EQ(groups, (std::vector<std::string>{"0000000000", "0000000200", "0000000400"}));
  EXPECT_TRUE(fs::exists(opt.out_dir / "run.xdmf"));
  // series.csv: header + one row per report interval (400 / 50 = 8).
  const std::string series = slurp(opt.out_dir / "series.csv");
  EXPECT_EQ(std::count(series.begin(), series.end(), '\n'), 9) << series;
  const std::string summary = slurp(opt.out_dir / "summary.json");
  EXPECT_NE(summary.find("\"status\": \"done\""), std::string::npos) << summary;
  EXPECT_NE(summary.find("\"steps\": \"400\""), std::string::npos) << summary;
}

TEST(Integration, DemOnlySceneStartsNoFluidServer) {
  const auto scene = coord::parse_scene(kDemBox, "dem.pbtxt");
  coord::RunOptions opt;
  opt.transport = coord::Transport::kInproc;
  opt.out_dir = out_dir("dem");
  opt.progress = false;
  std::ostringstream log;
  ASSERT_EQ(coord::run_scene(scene, opt, log), 0) << log.str();
  EXPECT_EQ(log.str().find("fluid_server"), std::string::npos) << log.str();
  EXPECT_EQ(h5_groups(opt.out_dir / "run.h5", "/particles"),
            (std::vector<std::string>{"0000000000", "0000000050", "0000000100", "0000000150", "0000000200"}));
  EXPECT_TRUE(h5_groups(opt.out_dir / "run.h5", "/fields").empty());
  // At step 50 (t = 5 ms) no sphere has touched anything yet: free flight from the initial state.
  hid_t f = H5Fopen((opt.out_dir / "run.h5").c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(f, 0);
  hid_t d = H5Dopen2(f, "/particles/0000000050/position", H5P_DEFAULT);
  ASSERT_GE(d, 0);
  double pos[9];
  H5Dread(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, pos);
  H5Dclose(d);
  H5Fclose(f);
  const double t = 50 * 1e-4;
  // Velocity Verlet is exact for constant acceleration: round-off tolerance.
  EXPECT_NEAR(pos[8], 3e-3 - 0.5 * 9.81 * t * t, 1e-12);
  EXPECT_NEAR(pos[3], 2e-3 + 0.01 * t, 1e-12);
}

// A DEM server that answers through the real DemService but corrupts its replies from step `from` on.
enum class Fault { kWrongSubsteps, kWrongVersion, kGarbled, kWrongClock, kSlow, kFarAway };

void faulty_dem(const std::string& ep, Fault fault, std::atomic<bool>& stop, std::int64_t from = 3) {
  zmq::socket_t rep(lbmdem::process_context(), zmq::socket_type::rep);
  rep.set(zmq::sockopt::linger, 0);
  rep.set(zmq::sockopt::rcvtimeo, 100);
  rep.bind(ep);
  dem_service::DemService service("linear");
  while (!stop) {
    zmq::message_t m;
    if (!rep.recv(m)) continue;
    pb::Envelope req;
    req.ParseFromArray(m.data(), int(m.size()));
    lbmdem::ServeResult res;
    pb::Envelope reply;
    try {
      reply = service.handle(req, res);
    } catch (const std::exception& e) {
      reply = lbmdem::error_reply(req, e.what());
    }
    reply.set_protocol_version(lbmdem::kProtocolVersion);
    reply.set_sequence(req.sequence());
    std::string bytes = reply.SerializeAsString();
    if (req.has_advance() && req.step() >= from) {
      switch (fault) {
        case Fault::kWrongSubsteps:
          reply.mutable_advanced()->set_substeps_done(99);
          bytes = reply.SerializeAsString();
          break;
        case Fault::kWrongClock:
          reply.mutable_advanced()->set_clock_substeps(reply.advanced().clock_substeps() + 1);
          bytes = reply.SerializeAsString();
          break;
        case Fault::kWrongVersion:
          reply.set_protocol_version(pb::Version(99));
          bytes = reply.SerializeAsString();
          break;
        case Fault::kGarbled:
          bytes = "\x0a\xff\xff\xff\x01 not a protobuf";
          break;
        case Fault::kSlow:  // a correct reply, late: 8 of the coordinator's 50 ms wait slices
          if (req.step() <= 5) std::this_thread::sleep_for(std::chrono::milliseconds(400));
          break;
        case Fault::kFarAway:  // a well-formed reply with a particle far outside the domain
          if (reply.has_advanced() && reply.advanced().particles().position_size() > 0) {
            reply.mutable_advanced()->mutable_particles()->set_position(0, 1.0);
            bytes = reply.SerializeAsString();
          }
          break;
      }
    }
    rep.send(zmq::buffer(bytes), zmq::send_flags::none);
  }
}

std::string fault_name(const ::testing::TestParamInfo<std::pair<Fault, const char*>>& info) {
  static const char* const names[] = {"WrongSubsteps", "WrongVersion", "Garbled", "WrongClock"};
  return names[int(info.param.first)];
}

// A fluid with one sphere in it, for the faults on the direct path.
const char* kFluidAndSphere = R"(name: "sphere in a duct"
domain { size { x: 16e-6 y: 12e-6 z: 12e-6 } periodic_x: true }
fluid { density: 1000 kinematic_viscosity: 1e-6 dx: 1e-6 tau: 0.8 pressure_gradient { x: 1e6 } }
particles {
  normal_stiffness: 20 restitution: 0.5 friction: 0.3
  particle { radius: 2.5e-6 density: 2500 position { x: 8e-6 y: 6e-6 z: 6e-6 } }
}
time { steps: 40 }
output { particle_interval: 20 report_interval: 20 }
)";

// A run against faulty_dem(fault) at a fresh inproc endpoint: the DEM-only box on the hub, or
// the sphere in a duct (the fluid server a thread of the coordinator, so that it reaches the
// inproc DEM) on `path`.
struct FaultyRun {
  int code = -1;
  std::string log;
  fs::path out;
};

FaultyRun run_with_faulty_dem(Fault fault, bool with_fluid, coord::CouplingPath path, const std::string& tag,
                              double timeout, std::int64_t from = 3) {
  static std::atomic<int> n{0};
  const std::string ep = "inproc://faulty-dem-" + std::to_string(n++);
  std::atomic<bool> stop{false};
  std::thread server([&] { faulty_dem(ep, fault, stop, from); });
  const auto scene = coord::parse_scene(with_fluid ? kFluidAndSphere : kDemBox, "scene.pbtxt");
  coord::RunOptions opt;
  if (with_fluid) opt.transport = coord::Transport::kInproc;
  opt.dem_endpoint = ep;
  opt.coupling = path;
  opt.out_dir = out_dir(tag);
  opt.progress = false;
  opt.timeout = timeout;
  std::ostringstream log;
  FaultyRun r;
  r.code = coord::run_scene(scene, opt, log);
  stop = true;
  server.join();
  r.log = log.str();
  r.out = opt.out_dir;
  return r;
}

class FaultyDem : public ::testing::TestWithParam<std::pair<Fault, const char*>> {};

// Exit 3 naming the DEM server, step 3 and `what`; what was written before the fault stays readable.
void expect_refused_at_step_3(const FaultyRun& r, const char* what) {
  EXPECT_EQ(r.code, 3) << r.log;
  EXPECT_NE(r.log.find("dem_server at step 3:"), std::string::npos) << r.log;
  EXPECT_NE(r.log.find(what), std::string::npos) << r.log;
  EXPECT_EQ(h5_groups(r.out / "run.h5", "/particles"), (std::vector<std::string>{"0000000000"}));
  EXPECT_NE(slurp(r.out / "summary.json").find("server_failed"), std::string::npos);
}

TEST_P(FaultyDem, CoordinatorRefusesTheReplyWithExit3NamingServerAndStep) {
  expect_refused_at_step_3(run_with_faulty_dem(GetParam().first, false, coord::CouplingPath::kAuto, "faulty", 5),
                           GetParam().second);
}

// A slow but answering server is waited for (within the timeout), not declared dead.
TEST(Integration, SlowButAnsweringServerIsWaitedFor) {
  const auto t0 = std::chrono::steady_clock::now();
  const FaultyRun r = run_with_faulty_dem(Fault::kSlow, false, coord::CouplingPath::kAuto, "slow",
                                          2);  // each slow reply: a fifth of it
  const double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(r.code, 0) << r.log;
  EXPECT_GT(took, 3 * 0.4);  // it did wait for the three slow replies
  EXPECT_NE(slurp(r.out / "summary.json").find("\"done\""), std::string::npos);
}

// The same faults on the direct path: the fluid server is the DEM's client (a thread of the
// coordinator, so that it reaches the inproc DEM), stops at the faulty reply or failure, and the
// coordinator names the DEM server and the step as on the hub path.
TEST_P(FaultyDem, DirectPathRefusesTheReplyWithExit3NamingServerAndStep) {
  const FaultyRun r = run_with_faulty_dem(GetParam().first, true, coord::CouplingPath::kDirect, "faulty_direct", 5);
  EXPECT_NE(r.log.find("coupling over the direct path"), std::string::npos) << r.log;
  expect_refused_at_step_3(r, GetParam().second);
}

// A slow DEM on the direct path is waited for by the fluid server, within the timeout.
TEST(Integration, SlowButAnsweringDemIsWaitedForOnTheDirectPath) {
  const auto t0 = std::chrono::steady_clock::now();
  const FaultyRun r = run_with_faulty_dem(Fault::kSlow, true, coord::CouplingPath::kDirect, "slow_direct", 2);
  const double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(r.code, 0) << r.log;
  EXPECT_GT(took, 3 * 0.4);
  EXPECT_NE(slurp(r.out / "summary.json").find("\"coupling\": \"direct\""), std::string::npos);
}

// A summary field of a run directory ("key": value up to the line's end), or "<none>".
std::string summary_field(const fs::path& dir, const std::string& key) {
  const std::string json = slurp(dir / "summary.json");
  const auto at = json.find("\"" + key + "\"");
  return at == std::string::npos ? std::string("<none>") : json.substr(at, json.find('\n', at) - at);
}

// A failed run ends alike on both paths: the same message (the first line naming a server), and
// a summary that stops at the same step with the same DEM figures. The faults: states the fluid
// server refuses (a particle 1 m away) from the DEM's step 3 (the fluid fails in step 4, inside
// a request) or 20 (in step 21, the first of a request), a refused reply (wrong sub-step count)
// and a DEM failure (a garbled reply).
TEST(Integration, AFailedRunEndsAlikeOnBothPaths) {
  struct Case {
    Fault fault;
    std::int64_t from;
    const char* message;  // the start of the line naming the server
  };
  for (const Case& f : {Case{Fault::kFarAway, 3, "coordinator: fluid_server at step 4: error reply: "},
                        Case{Fault::kFarAway, 20, "coordinator: fluid_server at step 21: error reply: "},
                        Case{Fault::kWrongSubsteps, 5, "coordinator: dem_server at step 5: took 99 sub-steps"},
                        Case{Fault::kGarbled, 5, "coordinator: dem_server at step 5: garbled reply"}}) {
    std::string messages[2];
    fs::path dirs[2];
    const coord::CouplingPath paths[2] = {coord::CouplingPath::kHub, coord::CouplingPath::kDirect};
    for (int k = 0; k < 2; ++k) {
      const FaultyRun r =
          run_with_faulty_dem(f.fault, true, paths[k], k == 0 ? "failed_hub" : "failed_direct", 5, f.from);
      dirs[k] = r.out;
      EXPECT_EQ(r.code, 3) << r.log;
      const auto at =
          r.log.find("coordinator: " + std::string(f.fault == Fault::kFarAway ? "fluid" : "dem") + "_server at step ");
      ASSERT_NE(at, std::string::npos) << r.log;
      messages[k] = r.log.substr(at, r.log.find('\n', at) - at);
    }
    EXPECT_EQ(messages[0].rfind(f.message, 0), 0u) << messages[0];
    EXPECT_EQ(messages[0], messages[1]);
    for (const char* key :
         {"steps", "dem_substeps_total", "kinetic_energy", "max_overlap_ratio", "max_particle_speed", "status"})
      EXPECT_EQ(summary_field(dirs[0], key), summary_field(dirs[1], key)) << key << ", fault from step " << f.from;
  }
}

INSTANTIATE_TEST_SUITE_P(Faults, FaultyDem,
                         ::testing::Values(std::make_pair(Fault::kWrongSubsteps, "took 99 sub-steps, expected 100"),
                                           std::make_pair(Fault::kWrongClock, "clock at sub-step 301, expected 300"),
                                           std::make_pair(Fault::kWrongVersion, "protocol version 99"),
                                           std::make_pair(Fault::kGarbled, "garbled reply")),
                         fault_name);

// ---- child processes over ipc ------------------------------------------------------------------

void kill_child_and_expect_exit3(const char* scene_text, const char* child_name, const char* tag,
                                 const std::vector<std::string>& extra = {}) {
  const fs::path dir = out_dir(tag);
  fs::create_directories(dir);
  const fs::path scene = dir / "scene.pbtxt";
  std::ofstream(scene) << scene_text;
  std::vector<std::string> args = {"run", scene.string(), "--out", (dir / "out").string(), "--timeout", "10"};
  args.insert(args.end(), extra.begin(), extra.end());
  Proc c = start_coordinator(args);
  // Wait until the child is started and the run has written its first frame.
  const std::regex started(std::string("started ") + child_name + " \\(pid ([0-9]+)\\)");
  std::smatch m;
  pid_t child = -1;
  std::vector<pid_t> all_children;
  const auto deadline = std::chrono::steady_clock::now() + 30s;
  while (std::chrono::steady_clock::now() < deadline) {
    c.read_some();
    if (child < 0 && std::regex_search(c.err, m, started)) child = pid_t(std::stoi(m[1]));
    if (child > 0 && c.err.find("step ") != std::string::npos) break;  // progress: the loop runs
    std::this_thread::sleep_for(20ms);
  }
  ASSERT_GT(child, 0) << c.err;
  const std::regex any("started [a-z_]+ \\(pid ([0-9]+)\\)");
  for (std::sregex_iterator it(c.err.begin(), c.err.end(), any), end; it != end; ++it)
    all_children.push_back(pid_t(std::stoi((*it)[1])));
  ASSERT_EQ(kill(child, SIGKILL), 0);
  const auto t0 = std::chrono::steady_clock::now();
  int status = 0;
  pid_t r = 0;
  while ((r = waitpid(c.pid, &status, WNOHANG)) == 0 && std::chrono::steady_clock::now() - t0 < 20s)
    std::this_thread::sleep_for(10ms);
  c.read_some();
  ASSERT_EQ(r, c.pid) << "coordinator still running 20 s after the child died\n" << c.err;
  const double waited = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_LT(waited, 10.0) << "must stop within the 10 s timeout";
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 3) << c.err;
  EXPECT_NE(c.err.find(std::string(child_name) + " at step"), std::string::npos) << c.err;
  EXPECT_NE(c.err.find("killed by signal 9"), std::string::npos) << c.err;
  for (const std::string& e : extra) {
    if (e == "direct" || e == "hub") {
      EXPECT_NE(c.err.find("coupling over the " + std::string(e == "hub" ? "hub" : "direct path")), std::string::npos)
          << c.err;
    }
    if (e == "direct") {  // the DEM died while the fluid server was its client
      EXPECT_NE(c.err.find("(during the fluid server's steps "), std::string::npos) << c.err;
    }
  }
  for (pid_t p : all_children) EXPECT_FALSE(alive(p)) << "process " << p << " left behind";
  // run.h5 readable up to the last completed output.
  const auto groups =
      h5_groups(dir / "out" / "run.h5", child_name == std::string("fluid_server") ? "/fields" : "/particles");
  ASSERT_FALSE(groups.empty());
  EXPECT_NE(groups.front(), "<unreadable>");
  close(c.err_fd);
}

TEST(Integration, KillMinus9OfFluidServerGivesExit3) {
  kill_child_and_expect_exit3(R"(domain { size { x: 16e-6 y: 16e-6 z: 16e-6 } periodic_x: true }
fluid { density: 1000 kinematic_viscosity: 1e-6 dx: 1e-6 tau: 0.8 pressure_gradient { x: 1e6 } }
time { steps: 100000000 }
output { field_interval: 10000000 report_interval: 100 }
)",
                              "fluid_server", "kill_fluid");
}

TEST(Integration, KillMinus9OfDemServerGivesExit3) {
  std::string scene = kDemBox;
  scene.replace(scene.find("steps: 200"), 10, "steps: 100000000");
  // Frames rare: the output estimate of 1e8 steps must fit the disk (the run is killed early).
  scene.replace(scene.find("particle_interval: 50 report_interval: 50"), 41,
                "particle_interval: 10000000 report_interval: 100");
  kill_child_and_expect_exit3(scene.c_str(), "dem_server", "kill_dem");
}

// The direct path with the servers as child processes: the DEM killed with -9, or stopped, while
// the fluid server is its client.
// The sphere in a duct, run for as long as a test needs (it is stopped from outside).
const std::string kLongFluidAndSphere = [] {
  std::string text = kFluidAndSphere;
  text.replace(text.find("time { steps: 40 }"), 18, "time { steps: 100000000 }");
  // Frames rare: the output estimate of 1e8 steps must fit the disk (the run is stopped early).
  text.replace(text.find("particle_interval: 20 report_interval: 20"), 42,
               "particle_interval: 10000000 report_interval: 100");
  return text;
}();

TEST(Integration, KillMinus9OfDemServerOnTheDirectPathGivesExit3) {
  kill_child_and_expect_exit3(kLongFluidAndSphere.c_str(), "dem_server", "kill_dem_direct", {"--coupling", "direct"});
}

// The same through the hub, which the coupled runs with child processes no longer take by default.
TEST(Integration, KillMinus9OfDemServerOnTheHubWithAFluidGivesExit3) {
  kill_child_and_expect_exit3(kLongFluidAndSphere.c_str(), "dem_server", "kill_dem_hub", {"--coupling", "hub"});
}

}  // namespace

namespace {

TEST(Integration, SigtermEndsChildrenAndKeepsOutput) {
  const fs::path dir = out_dir("sigterm");
  fs::create_directories(dir);
  const fs::path scene = dir / "scene.pbtxt";
  std::ofstream(scene) << R"(domain { size { x: 16e-6 y: 16e-6 z: 16e-6 } periodic_x: true }
fluid { density: 1000 kinematic_viscosity: 1e-6 dx: 1e-6 tau: 0.8 pressure_gradient { x: 1e6 } }
time { steps: 100000000 }
output { field_interval: 10000000 report_interval: 100 }
)";
  Proc c = start_coordinator({"run", scene.string(), "--out", (dir / "out").string()});
  const std::regex started("started fluid_server \\(pid ([0-9]+)\\)");
  std::smatch m;
  pid_t child = -1;
  const auto deadline = std::chrono::steady_clock::now() + 30s;
  while (std::chrono::steady_clock::now() < deadline) {
    c.read_some();
    if (child < 0 && std::regex_search(c.err, m, started)) child = pid_t(std::stoi(m[1]));
    if (child > 0 && c.err.find("step ") != std::string::npos) break;
    std::this_thread::sleep_for(20ms);
  }
  ASSERT_GT(child, 0) << c.err;
  ASSERT_EQ(kill(c.pid, SIGTERM), 0);
  int status = 0;
  const auto t0 = std::chrono::steady_clock::now();
  pid_t r = 0;
  while ((r = waitpid(c.pid, &status, WNOHANG)) == 0 && std::chrono::steady_clock::now() - t0 < 20s)
    std::this_thread::sleep_for(10ms);
  c.read_some();
  ASSERT_EQ(r, c.pid) << c.err;
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 130) << c.err;
  std::this_thread::sleep_for(100ms);
  EXPECT_FALSE(alive(child)) << "fluid_server left behind";
  const auto groups = h5_groups(dir / "out" / "run.h5", "/fields");
  ASSERT_FALSE(groups.empty());
  EXPECT_NE(groups.front(), "<unreadable>");
  EXPECT_NE(slurp(dir / "out" / "summary.json").find("interrupted"), std::string::npos);
  close(c.err_fd);
}

}  // namespace

namespace {

const char* kLongFluid = R"(domain { size { x: 16e-6 y: 16e-6 z: 16e-6 } periodic_x: true }
fluid { density: 1000 kinematic_viscosity: 1e-6 dx: 1e-6 tau: 0.8 pressure_gradient { x: 1e6 } }
time { steps: 100000000 }
output { field_interval: 10000000 report_interval: 100 }
)";

// Starts the coordinator on `scene_text` and waits until the run is under way; returns the
// coordinator and the pids of the servers it started.
std::pair<Proc, std::vector<pid_t>> start_running(const fs::path& dir, const char* scene_text,
                                                  const std::vector<std::string>& extra) {
  fs::create_directories(dir);
  const fs::path scene = dir / "scene.pbtxt";
  std::ofstream(scene) << scene_text;
  std::vector<std::string> args = {"run", scene.string(), "--out", (dir / "out").string()};
  args.insert(args.end(), extra.begin(), extra.end());
  Proc c = start_coordinator(args);
  const auto deadline = std::chrono::steady_clock::now() + 30s;
  while (std::chrono::steady_clock::now() < deadline && c.err.find("step ") == std::string::npos) {
    c.read_some();
    std::this_thread::sleep_for(20ms);
  }
  std::vector<pid_t> children;
  const std::regex any("started [a-z_]+ \\(pid ([0-9]+)\\)");
  for (std::sregex_iterator it(c.err.begin(), c.err.end(), any), end; it != end; ++it)
    children.push_back(pid_t(std::stoi((*it)[1])));
  return {std::move(c), children};
}

int wait_exit(Proc& c, std::chrono::seconds limit, double* waited) {
  const auto t0 = std::chrono::steady_clock::now();
  int status = 0;
  pid_t r = 0;
  while ((r = waitpid(c.pid, &status, WNOHANG)) == 0 && std::chrono::steady_clock::now() - t0 < limit)
    std::this_thread::sleep_for(10ms);
  c.read_some();
  *waited = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (r != c.pid) {
    kill(c.pid, SIGKILL);
    waitpid(c.pid, &status, 0);
    return -1;
  }
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

// A server stopped with SIGSTOP answers nothing: the coordinator gives up after its timeout
// (here 2 s) with exit 3 and a message, and ends the stopped child too.
TEST(Integration, StoppedServerTimesOutWithExit3) {
  auto [c, children] = start_running(out_dir("sigstop"), kLongFluid, {"--timeout", "2"});
  ASSERT_EQ(children.size(), 1u) << c.err;
  ASSERT_EQ(kill(children[0], SIGSTOP), 0);
  double waited = 0;
  const int code = wait_exit(c, 30s, &waited);
  EXPECT_EQ(code, 3) << c.err;
  EXPECT_GE(waited, 1.0);   // it waited for the timeout
  EXPECT_LT(waited, 10.0);  // and not much longer: timeout + ending the child
  EXPECT_NE(c.err.find("fluid_server at step"), std::string::npos) << c.err;
  EXPECT_NE(c.err.find("no reply within 2000 ms"), std::string::npos) << c.err;
  std::this_thread::sleep_for(100ms);
  EXPECT_FALSE(alive(children[0])) << "stopped server left behind";
  close(c.err_fd);
}

// A stopped DEM on the direct path: the fluid server's wait for it times out (2 s), and the
// coordinator names the DEM server.
TEST(Integration, StoppedDemOnTheDirectPathTimesOutWithExit3) {
  auto [c, children] = start_running(out_dir("sigstop_dem"), kLongFluidAndSphere.c_str(), {"--timeout", "2"});
  ASSERT_EQ(children.size(), 2u) << c.err;
  EXPECT_NE(c.err.find("coupling over the direct path"), std::string::npos) << c.err;
  ASSERT_EQ(kill(children[1], SIGSTOP), 0);  // fluid_server starts first, dem_server second
  double waited = 0;
  const int code = wait_exit(c, 30s, &waited);
  EXPECT_EQ(code, 3) << c.err;
  EXPECT_GE(waited, 1.0);
  EXPECT_LT(waited, 10.0);
  EXPECT_NE(c.err.find("dem_server at step"), std::string::npos) << c.err;
  EXPECT_NE(c.err.find("no reply within 2000 ms"), std::string::npos) << c.err;
  std::this_thread::sleep_for(100ms);
  for (pid_t p : children) EXPECT_FALSE(alive(p)) << "process " << p << " left behind";
  close(c.err_fd);
}

// A coordinator killed with -9 leaves no server running: the children have a parent-death signal.
TEST(Integration, CoordinatorKilledLeavesNoServer) {
  auto [c, children] = start_running(out_dir("killcoord"), kLongFluid, {});
  ASSERT_EQ(children.size(), 1u) << c.err;
  ASSERT_EQ(kill(c.pid, SIGKILL), 0);
  int status = 0;
  waitpid(c.pid, &status, 0);
  const auto t0 = std::chrono::steady_clock::now();
  while (alive(children[0]) && std::chrono::steady_clock::now() - t0 < 5s) std::this_thread::sleep_for(10ms);
  EXPECT_FALSE(alive(children[0])) << "fluid_server outlived the coordinator";
  close(c.err_fd);
}

// The ipc:// sockets of a run live in a directory of its own under $TMPDIR, removed when the run
// ends, whether it ends done, with a failed server or by a signal; one left by a coordinator killed
// with -9 is removed by the next coordinator that makes one.
TEST(Integration, RunsLeaveNoSocketFilesBehind) {
  const fs::path dir = out_dir("sockets");
  const fs::path tmp = dir / "tmp";
  fs::create_directories(tmp);
  auto leftovers = [&] {
    std::vector<std::string> names;
    for (const auto& e : fs::directory_iterator(tmp)) names.push_back(e.path().filename().string());
    return names;
  };
  const std::vector<std::pair<std::string, std::string>> env = {{"TMPDIR", tmp.string()}};
  const fs::path scene = dir / "scene.pbtxt";
  std::ofstream(scene) << kFluidAndSphere;
  double waited = 0;
  for (const char* path : {"hub", "direct"}) {  // done
    Proc c = start_coordinator({"run", scene.string(), "--out", (dir / path).string(), "--coupling", path}, env);
    EXPECT_EQ(wait_exit(c, 60s, &waited), 0) << c.err;
    EXPECT_TRUE(leftovers().empty()) << path << ": " << leftovers().front();
    close(c.err_fd);
  }
  {  // the DEM server killed: exit 3
    const fs::path long_scene = dir / "long.pbtxt";
    std::ofstream(long_scene) << kLongFluidAndSphere;
    Proc c =
        start_coordinator({"run", long_scene.string(), "--out", (dir / "killed").string(), "--timeout", "10"}, env);
    const std::regex started("started dem_server \\(pid ([0-9]+)\\)");
    std::smatch m;
    const auto deadline = std::chrono::steady_clock::now() + 30s;
    while (std::chrono::steady_clock::now() < deadline && !std::regex_search(c.err, m, started)) {
      c.read_some();
      std::this_thread::sleep_for(20ms);
    }
    ASSERT_TRUE(std::regex_search(c.err, m, started)) << c.err;
    EXPECT_EQ(leftovers().size(), 1u);  // the run's socket directory, while it runs
    ASSERT_EQ(kill(pid_t(std::stoi(m[1])), SIGKILL), 0);
    EXPECT_EQ(wait_exit(c, 30s, &waited), 3) << c.err;
    EXPECT_TRUE(leftovers().empty());
    close(c.err_fd);
  }
  {  // the coordinator killed with -9 leaves its directory; the next run removes it
    const fs::path long_fluid = dir / "long_fluid.pbtxt";
    std::ofstream(long_fluid) << kLongFluid;
    Proc c = start_coordinator({"run", long_fluid.string(), "--out", (dir / "sigkill").string()}, env);
    const auto deadline = std::chrono::steady_clock::now() + 30s;
    while (std::chrono::steady_clock::now() < deadline && c.err.find("step ") == std::string::npos) {
      c.read_some();
      std::this_thread::sleep_for(20ms);
    }
    ASSERT_EQ(kill(c.pid, SIGKILL), 0);
    int status = 0;
    waitpid(c.pid, &status, 0);
    close(c.err_fd);
    EXPECT_EQ(leftovers().size(), 1u);
    Proc next = start_coordinator({"run", scene.string(), "--out", (dir / "after").string()}, env);
    EXPECT_EQ(wait_exit(next, 60s, &waited), 0) << next.err;
    EXPECT_TRUE(leftovers().empty());
    close(next.err_fd);
  }
}

// Process hygiene (issue 24 class 10). A --dem-command wrapper whose child does the work: when
// the run fails (the DEM stopped, exit 3) the child is ended with the wrapper's process group.
TEST(Integration, AWrapperCommandsChildEndsWithTheRun) {
  const fs::path dir = out_dir("wrapper");
  fs::create_directories(dir);
  const fs::path scene = dir / "scene.pbtxt", pid_file = dir / "dem.pid";
  std::string text = kDemBox;
  text.replace(text.find("steps: 200"), 10, "steps: 100000000");
  text.replace(text.find("particle_interval: 50 report_interval: 50"), 41,
               "particle_interval: 10000000 report_interval: 100");
  std::ofstream(scene) << text;
  const std::string dem = std::string(LBMDEM_BINARY_DIR) + "/dem_server";
  const std::string wrapper =
      "sh -c '" + dem + " --bind {endpoint} --contact linear & echo $! > " + pid_file.string() + "; wait'";
  Proc c = start_coordinator(
      {"run", scene.string(), "--out", (dir / "out").string(), "--timeout", "2", "--dem-command", wrapper});
  const auto deadline = std::chrono::steady_clock::now() + 30s;
  while (std::chrono::steady_clock::now() < deadline && c.err.find("step ") == std::string::npos) {
    c.read_some();
    std::this_thread::sleep_for(20ms);
  }
  ASSERT_NE(c.err.find("step "), std::string::npos) << c.err;
  pid_t worker = -1;
  std::ifstream(pid_file) >> worker;
  ASSERT_GT(worker, 0);
  ASSERT_EQ(kill(worker, SIGSTOP), 0);  // the DEM stops answering: the run times out
  double waited = 0;
  EXPECT_EQ(wait_exit(c, 30s, &waited), 3) << c.err;
  const auto t0 = std::chrono::steady_clock::now();
  while (it::running(worker) && std::chrono::steady_clock::now() - t0 < 5s) std::this_thread::sleep_for(10ms);
  EXPECT_FALSE(it::running(worker)) << "the wrapper's child " << worker << " outlived the run";
  if (it::running(worker)) kill(worker, SIGKILL);
  close(c.err_fd);
}

// A closed stderr (`coordinator run ... 2>&1 | head -2`) ends no run: exit 0, the output whole.
TEST(Integration, AClosedStderrDoesNotEndTheRun) {
  const fs::path dir = out_dir("sigpipe");
  fs::create_directories(dir);
  const fs::path scene = dir / "scene.pbtxt";
  std::ofstream(scene) << kFluidAndSphere;
  Proc c = start_coordinator({"run", scene.string(), "--out", (dir / "out").string()});
  close(c.err_fd);  // nobody reads the messages
  int status = 0;
  ASSERT_EQ(waitpid(c.pid, &status, 0), c.pid);
  ASSERT_TRUE(WIFEXITED(status)) << "ended by signal " << (WIFSIGNALED(status) ? WTERMSIG(status) : 0);
  EXPECT_EQ(WEXITSTATUS(status), 0);
  EXPECT_NE(slurp(dir / "out" / "summary.json").find("\"done\""), std::string::npos);
  EXPECT_FALSE(h5_groups(dir / "out" / "run.h5", "/particles").empty());
}

// A flow that accelerates without bound (fully periodic, no walls) passes the speed of sound:
// exit 4 naming the step and the cause, and no frame with non-finite values is written.
// The particle checks: the limits of the scene's stability block stop the run with exit 4, naming
// the particle (or pair), the quantity and a likely cause.
TEST(Integration, ParticleLimitsStopWithExit4NamingTheParticle) {
  const std::string base = R"(domain { size { x: 4e-3 y: 4e-3 z: 4e-3 } }
time { steps: 200 dt: 1e-4 }
output { particle_interval: 50 report_interval: 50 }
particles {
  normal_stiffness: 20 restitution: 0.5 friction: 0.3
  particle { id: 11 radius: 2e-4 density: 2500 position { x: 1.5e-3 y: 2e-3 z: 2e-3 } velocity { x: 0.5 } }
  particle { id: 12 radius: 2e-4 density: 2500 position { x: 2.5e-3 y: 2e-3 z: 2e-3 } velocity { x: -0.5 } }
}
)";
  struct Case {
    std::string stability, expect;
  };
  for (const Case& c : {Case{"stability { max_overlap: 0.02 }",
                             "above the limit 0.02 (stability.max_overlap) between particles 11 and 12; likely cause:"},
                        // Starting above the limit is refused before the run (scene.cpp): gravity
                        // takes particle 11 from 0.5 to 0.7 m/s in the first step.
                        Case{"stability { max_particle_speed: 0.6 }\ngravity { x: 2000 }",
                             "particle 11 moves at 0.7 m/s, above the limit 0.6 m/s (stability.max_particle_speed)"}}) {
    const auto scene = coord::parse_scene(base + c.stability, "limits.pbtxt");
    coord::RunOptions opt;
    opt.transport = coord::Transport::kInproc;
    opt.out_dir = out_dir("limits");
    opt.progress = false;
    std::ostringstream log;
    EXPECT_EQ(coord::run_scene(scene, opt, log), 4) << log.str();
    EXPECT_NE(log.str().find(c.expect), std::string::npos) << log.str();
    const std::string summary = slurp(opt.out_dir / "summary.json");
    EXPECT_NE(summary.find("\"unstable\""), std::string::npos);
    // No end-of-run agglomerates for a run that did not finish (not a count of 0).
    EXPECT_EQ(summary.find("\"agglomerate_count\""), std::string::npos) << summary;
    EXPECT_EQ(summary.find("\"single_particles\""), std::string::npos) << summary;
  }
}

// The servers as child processes over tcp on the loopback interface.
TEST(Integration, CoupledRunOverTcp) {
  const auto dir = out_dir("tcp");
  fs::create_directories(dir);
  std::ofstream(dir / "scene.pbtxt") << kDemBox;
  Proc c = start_coordinator(
      {"run", (dir / "scene.pbtxt").string(), "--out", (dir / "out").string(), "--transport", "tcp", "--quiet"});
  double waited = 0;
  EXPECT_EQ(wait_exit(c, 60s, &waited), 0) << c.err;
  EXPECT_NE(c.err.find("on tcp://127.0.0.1:"), std::string::npos) << c.err;
  EXPECT_EQ(h5_groups(dir / "out" / "run.h5", "/particles").size(), 5u);  // steps 0, 50, ..., 200
  close(c.err_fd);
}

TEST(Integration, InstabilityStopsWithExit4) {
  auto dir = out_dir("unstable");
  fs::create_directories(dir);
  std::ofstream(dir / "scene.pbtxt")
      << R"(domain { size { x: 8e-6 y: 8e-6 z: 8e-6 } periodic_x: true periodic_y: true periodic_z: true }
fluid { density: 1000 kinematic_viscosity: 1e-6 dx: 1e-6 tau: 0.8 pressure_gradient { x: 1e8 } }
time { steps: 100000 }
output { field_interval: 100000 report_interval: 50 }
)";
  Proc c = start_coordinator({"run", (dir / "scene.pbtxt").string(), "--out", (dir / "out").string()});
  double waited = 0;
  const int code = wait_exit(c, 60s, &waited);
  EXPECT_EQ(code, 4) << c.err;
  EXPECT_NE(c.err.find("fluid became unstable at step"), std::string::npos) << c.err;
  // The default limit (stability.max_lattice_speed 0.4) stops it, naming the cell and the cause.
  EXPECT_NE(c.err.find("above the limit 0.4 (stability.max_lattice_speed) at cell ("), std::string::npos) << c.err;
  EXPECT_NE(c.err.find("likely cause: Mach number too high"), std::string::npos) << c.err;
  EXPECT_NE(slurp(dir / "out" / "summary.json").find("\"unstable\""), std::string::npos);
  // Only the initial frame was written (the next was due at step 100000).
  EXPECT_EQ(h5_groups(dir / "out" / "run.h5", "/fields"), (std::vector<std::string>{"0000000000"}));
  close(c.err_fd);
}

}  // namespace

// ---- the direct path against the hub ---------------------------------------------------------

namespace {

const std::string kAdhesiveDuct = std::string("name: \"adhesive duct\"\n") + it::kAdhesiveDuctBody +
                                  "time { steps: 120 }\n"
                                  "output { field_interval: 60 particle_interval: 30 report_interval: 30 }\n";

// A run of the scene `text` on `path` into `dir`, with the other options as `opt` has them (no
// progress line); its exit code, and its log in *log_out.
int run_text(const std::string& text, coord::CouplingPath path, const fs::path& dir, coord::RunOptions opt,
             std::string* log_out) {
  const auto scene = coord::parse_scene(text, "scene.pbtxt");
  opt.coupling = path;
  opt.out_dir = dir;
  opt.progress = false;
  std::ostringstream log;
  const int code = coord::run_scene(scene, opt, log);
  if (log_out) *log_out = log.str();
  return code;
}

int run_inproc(const std::string& text, coord::CouplingPath path, const fs::path& dir, std::string* log_out = nullptr,
               std::int64_t checkpoint_every = 0, double batch_seconds = 0.5) {
  coord::RunOptions opt;
  opt.transport = coord::Transport::kInproc;
  opt.checkpoint_every = checkpoint_every;
  opt.direct_batch_seconds = batch_seconds;
  return run_text(text, path, dir, opt, log_out);
}

// Output that cannot be written once the run has started exits 5 ("output_failed"), not 2 (bad
// input) or 0: here run.xdmf.tmp, where each frame's XDMF is written, is a directory, so the
// first frame fails; and summary.json.tmp, so the finished run cannot leave its summary.
TEST(Integration, OutputThatCannotBeWrittenExitsWith5) {
  for (const char* blocked : {"run.xdmf.tmp", "summary.json.tmp"}) {
    const fs::path dir = out_dir(std::string("blocked_") + blocked);
    fs::create_directories(dir / blocked / "x");  // a non-empty directory: no rename over it
    std::string log;
    EXPECT_EQ(run_inproc(kDemBox, coord::CouplingPath::kAuto, dir, &log), coord::kExitOutputFailed) << blocked << "\n"
                                                                                                    << log;
    if (std::string(blocked) == "run.xdmf.tmp") {
      const std::string summary = slurp(dir / "summary.json");
      EXPECT_NE(summary.find("\"status\": \"output_failed\""), std::string::npos) << summary;
      EXPECT_NE(summary.find("run.xdmf.tmp"), std::string::npos) << summary;
    } else {
      EXPECT_NE(log.find("could not write summary.json"), std::string::npos) << log;
      EXPECT_FALSE(fs::exists(dir / "summary.json"));
    }
  }
}

// An integer field of summary.json ("key": "123"), or -1.
long long summary_int(const fs::path& dir, const std::string& key) {
  const std::string json = slurp(dir / "summary.json");
  const auto at = json.find("\"" + key + "\": \"");
  return at == std::string::npos ? -1 : std::atoll(json.c_str() + at + key.size() + 5);
}

// The series without its last two columns (wall time and MLUPS).
std::string series_without_timing(const fs::path& file) {
  std::istringstream in(slurp(file));
  std::string line, out;
  while (std::getline(in, line)) {
    for (int k = 0; k < 2; ++k) line = line.substr(0, line.rfind(','));
    out += line + "\n";
  }
  return out;
}

// Two messages per step instead of four, and one coordinator request per event instead of one
// per step: the same work in the same order, so the same bits in every frame and row.
TEST(DirectPath, WritesTheHubsFramesBitForBitWithOneRequestPerEvent) {
  const fs::path hub = out_dir("direct_hub"), direct = out_dir("direct_direct"), stepwise = out_dir("direct_stepwise");
  std::string log;
  ASSERT_EQ(run_inproc(kAdhesiveDuct, coord::CouplingPath::kHub, hub, &log), 0) << log;
  EXPECT_EQ(log.find("direct path"), std::string::npos) << log;
  ASSERT_EQ(run_inproc(kAdhesiveDuct, coord::CouplingPath::kAuto, direct, &log), 0) << log;
  EXPECT_NE(log.find("coupling over the direct path"), std::string::npos) << log;
  // No batch time: the fluid server answers after every step, short of the event (no health,
  // no contact pairs asked), and the next request goes on from there.
  ASSERT_EQ(run_inproc(kAdhesiveDuct, coord::CouplingPath::kDirect, stepwise, &log, 0, 0.0), 0) << log;
  EXPECT_EQ(it::frames(direct / "run.h5").size(), 3u * 3 + 5u * 11);  // 3 field and 5 particle frames
  for (const fs::path& other : {direct, stepwise}) {
    it::expect_same_frames(hub / "run.h5", other / "run.h5");
    EXPECT_EQ(series_without_timing(hub / "series.csv"), series_without_timing(other / "series.csv"));
    const std::string sh = slurp(hub / "summary.json"), so = slurp(other / "summary.json");
    for (const char* key : {"\"max_overlap_ratio\"", "\"max_particle_speed\"", "\"kinetic_energy\"",
                            "\"agglomerate_count\"", "\"steps\"", "\"dem_substeps_total\""}) {
      auto value = [key](const std::string& json) {
        const auto at = json.find(key);
        return at == std::string::npos ? std::string("<none>") : json.substr(at, json.find('\n', at) - at);
      };
      EXPECT_EQ(value(sh), value(so)) << key;
    }
  }
  EXPECT_NE(slurp(hub / "summary.json").find("\"coupling\": \"hub\""), std::string::npos);
  EXPECT_NE(slurp(hub / "summary.json").find("\"agglomerate_count\""), std::string::npos);  // a finished run has them
  EXPECT_NE(slurp(direct / "summary.json").find("\"coupling\": \"direct\""), std::string::npos);
  EXPECT_EQ(summary_int(hub, "coupled_requests"), 120);
  EXPECT_EQ(summary_int(stepwise, "coupled_requests"), 120);
  // Events at 30, 60, 90 and 120: at least one request each, more only if 30 steps took 0.5 s.
  EXPECT_GE(summary_int(direct, "coupled_requests"), 4);
  EXPECT_LT(summary_int(direct, "coupled_requests"), 120);
}

// A checkpoint written on one path resumes on the other with the same bits.
TEST(DirectPath, ACheckpointOfOnePathResumesOnTheOther) {
  const fs::path ref = out_dir("direct_ref");
  ASSERT_EQ(run_inproc(kAdhesiveDuct, coord::CouplingPath::kHub, ref), 0);
  const coord::CouplingPath paths[2] = {coord::CouplingPath::kHub, coord::CouplingPath::kDirect};
  for (int k = 0; k < 2; ++k) {
    const fs::path run = out_dir("direct_resume_" + std::to_string(k));
    std::string log;
    ASSERT_EQ(run_inproc(kAdhesiveDuct, paths[k], run, &log, 60), 0) << log;  // the last checkpoint: step 60
    coord::ResolvedScene scene;
    std::int64_t every = 0;
    coord::RunOptions opt;
    opt.resume = coord::read_checkpoint(run, scene, &every);
    opt.checkpoint_every = every;
    opt.out_dir = run;
    opt.transport = coord::Transport::kInproc;
    opt.coupling = paths[1 - k];
    opt.progress = false;
    std::ostringstream resumed;
    ASSERT_EQ(coord::run_scene(scene, opt, resumed), 0) << resumed.str();
    EXPECT_NE(resumed.str().find("resumed at step 60"), std::string::npos) << resumed.str();
    it::expect_same_frames(ref / "run.h5", run / "run.h5");
    // The requests of both parts: 60 on the hub (one per step) and a few on the direct path.
    const std::int64_t requests = summary_int(run, "coupled_requests");
    EXPECT_GT(requests, 60) << "the checkpoint carries the first part's requests";
    EXPECT_LT(requests, 120);
  }
}

// A particle limit crossed between two events: the fluid server stops at that step and the
// coordinator refuses it with the hub's message, at the hub's step.
TEST(DirectPath, AParticleLimitStopsAtTheHubsStepWithTheHubsMessage) {
  const std::string scene = R"(name: "closing pair"
domain { size { x: 24e-6 y: 16e-6 z: 16e-6 } periodic_x: true }
fluid { density: 1000 kinematic_viscosity: 1e-6 dx: 1e-6 tau: 0.8 }
particles {
  normal_stiffness: 20 restitution: 0.5 friction: 0.3
  particle { id: 11 radius: 2.5e-6 density: 2500 position { x: 6.9e-6 y: 8e-6 z: 8e-6 } velocity { x: 0.5 } }
  particle { id: 12 radius: 2.5e-6 density: 2500 position { x: 12.1e-6 y: 8e-6 z: 8e-6 } velocity { x: -0.5 } }
}
time { steps: 200 }
output { report_interval: 100 }
stability { max_overlap: 0.001 }
)";
  std::string hub_log, direct_log;
  const fs::path hub_dir = out_dir("limit_hub"), direct_dir = out_dir("limit_direct");
  ASSERT_EQ(run_inproc(scene, coord::CouplingPath::kHub, hub_dir, &hub_log), 4) << hub_log;
  ASSERT_EQ(run_inproc(scene, coord::CouplingPath::kDirect, direct_dir, &direct_log), 4) << direct_log;
  auto message = [](const std::string& log) {
    const auto at = log.find("coordinator: particles became unstable at step ");
    return at == std::string::npos ? std::string("<none>") : log.substr(at, log.find('\n', at) - at);
  };
  EXPECT_NE(message(hub_log), "<none>") << hub_log;
  EXPECT_EQ(message(hub_log), message(direct_log));
  EXPECT_NE(message(direct_log).find("between particles 11 and 12"), std::string::npos) << direct_log;
  EXPECT_EQ(message(hub_log).find("at step 100"), std::string::npos) << "the limit must be crossed between events";
  // The summaries stop at the same step (the one before the refused reply), with the same maxima.
  for (const char* key : {"steps", "dem_substeps_total"})
    EXPECT_EQ(summary_int(hub_dir, key), summary_int(direct_dir, key)) << key;
  auto value = [](const fs::path& dir, const std::string& key) {
    const std::string json = slurp(dir / "summary.json");
    const auto at = json.find("\"" + key + "\"");
    return at == std::string::npos ? std::string("<none>") : json.substr(at, json.find('\n', at) - at);
  };
  for (const char* key : {"max_overlap_ratio", "max_particle_speed"})
    EXPECT_EQ(value(hub_dir, key), value(direct_dir, key)) << key;
}

// A run of the sphere in a duct against a fluid and a DEM server served by threads of this
// process at the given endpoints (--fluid, --dem): the coordinator connects to them.
int run_against_given_servers(const std::string& fluid_ep, const std::string& dem_ep, coord::CouplingPath path,
                              const fs::path& dir, std::string* log_out) {
  std::thread fluid([&] { fluid_service::serve(lbmdem::process_context(), fluid_ep, 20s); });
  std::thread dem([&] { dem_service::serve(lbmdem::process_context(), dem_ep, "linear", 20s); });
  coord::RunOptions opt;
  opt.fluid_endpoint = fluid_ep;
  opt.dem_endpoint = dem_ep;
  const int code = run_text(kFluidAndSphere, path, dir, opt, log_out);
  fluid.join();
  dem.join();
  return code;
}

// Servers the coordinator connects to rather than starts: a fluid server it did not start as its
// own thread may run in another process, which an inproc:// endpoint does not reach, so the
// direct path is not assumed. --coupling direct is refused with the reason, auto takes the hub.
TEST(DirectPath, IsRefusedWhereTheFluidServerIsNotTheCoordinatorsThread) {
  for (const auto path : {coord::CouplingPath::kDirect, coord::CouplingPath::kAuto}) {
    static std::atomic<int> n{0};
    const std::string fluid_ep = "inproc://outside-fluid-" + std::to_string(n),
                      dem_ep = "inproc://outside-dem-" + std::to_string(n++);
    const fs::path dir = out_dir("outside");
    std::string log;
    const int code = run_against_given_servers(fluid_ep, dem_ep, path, dir, &log);
    if (path == coord::CouplingPath::kDirect) {
      EXPECT_EQ(code, 2) << log;
      EXPECT_NE(log.find("--coupling direct: the DEM server's endpoint " + dem_ep + " is inproc://"), std::string::npos)
          << log;
    } else {
      EXPECT_EQ(code, 0) << log;
      EXPECT_NE(log.find("coupling over the hub (no direct path: "), std::string::npos) << log;
      EXPECT_NE(slurp(dir / "summary.json").find("\"coupling\": \"hub\""), std::string::npos);
    }
  }
}

// Servers given by ipc endpoints (threads of this process, as they could be processes anywhere):
// auto takes the hub, since it cannot know that they reach each other; direct takes the path.
TEST(DirectPath, AutoTakesTheHubForServersGivenByEndpoint) {
  for (const auto path : {coord::CouplingPath::kAuto, coord::CouplingPath::kDirect}) {
    const std::string stem =
        (fs::temp_directory_path() / ("lbmdem_given_" + std::to_string(getpid()) + "_" + std::to_string(int(path))))
            .string();
    std::string log;
    const int code =
        run_against_given_servers("ipc://" + stem + "-fluid", "ipc://" + stem + "-dem", path, out_dir("given"), &log);
    EXPECT_EQ(code, 0) << log;
    if (path == coord::CouplingPath::kAuto) {
      EXPECT_NE(log.find("coupling over the hub (no direct path: servers given by endpoint"), std::string::npos) << log;
    } else {
      EXPECT_NE(log.find("coupling over the direct path"), std::string::npos) << log;
    }
    for (const char* suffix : {"-fluid", "-dem"}) std::filesystem::remove(stem + suffix);
  }
}

}  // namespace
