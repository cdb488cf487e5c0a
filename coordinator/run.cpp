#include "run.hpp"

#include <fcntl.h>
#include <google/protobuf/util/json_util.h>
#include <signal.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <sstream>
#include <tuple>
#include <utility>

#include "agglomerates.hpp"
#include "checkpoint.pb.h"
#include "cpu_time.hpp"
#include "dem_service.hpp"
#include "duct.hpp"
#include "fluid_service.hpp"
#include "launch.hpp"
#include "output.hpp"
#include "summary.pb.h"
#include "transport.hpp"
#include "dem_step.hpp"
#include "units.hpp"

namespace coord {

namespace pb = lbmdem::pb;
namespace ck = lbmdem::checkpoint;

struct ResumePoint {
  ck::Checkpoint checkpoint;
};

std::filesystem::path checkpoint_path(const std::filesystem::path& run_dir) { return run_dir / "checkpoint.pb"; }
using Clock = std::chrono::steady_clock;

namespace {

std::atomic<int> g_signal{0};
extern "C" void on_signal(int sig) { g_signal = sig; }

struct Interrupted {
  int signal;
};

class Unstable : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Refuses an output directory the run could not write (before any server starts, creating
// nothing): the path must be a directory or not exist yet, and its nearest existing ancestor a
// directory this process may write in.
void check_output_dir(const std::filesystem::path& dir) {
  namespace fs = std::filesystem;
  std::error_code ec;
  fs::path probe = fs::absolute(dir, ec);
  if (ec) throw InputError("--out " + dir.string() + ": " + ec.message());
  while (!fs::exists(probe, ec) && probe.has_parent_path() && probe != probe.parent_path()) probe = probe.parent_path();
  if (!fs::is_directory(probe, ec))
    throw InputError("--out " + dir.string() + ": " + probe.string() + " exists and is not a directory");
  if (::access(probe.c_str(), W_OK | X_OK) != 0)
    throw InputError("--out " + dir.string() + ": cannot write in " + probe.string() + ": " + std::strerror(errno));
}

// Writes `bytes` to `path` so that a crash at any moment leaves either the old file or the new one:
// the bytes go to path.tmp, are flushed to the disk, and the temporary file is renamed over path
// (rename is atomic), then the directory entry is flushed too. With `stall_hook` (checkpoints),
// LBMDEM_TEST_CHECKPOINT_STALL_MS (a test hook) pauses half-way through the write, so that a test
// can kill the process there.
void write_atomically(const std::filesystem::path& path, const std::string& bytes, bool stall_hook = false) {
  const std::filesystem::path tmp = path.string() + ".tmp";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) throw OutputError(tmp.string() + ": cannot create: " + std::strerror(errno));
  const char* stall = stall_hook ? std::getenv("LBMDEM_TEST_CHECKPOINT_STALL_MS") : nullptr;
  std::size_t done = 0;
  bool stalled = false;
  while (done < bytes.size()) {
    std::size_t chunk = bytes.size() - done;
    if (stall && !stalled) chunk = std::max<std::size_t>(1, bytes.size() / 2);
    const ssize_t w = ::write(fd, bytes.data() + done, chunk);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) {
      const std::string why = std::strerror(errno);
      ::close(fd);
      ::unlink(tmp.c_str());
      throw OutputError(tmp.string() + ": write failed: " + why);
    }
    done += std::size_t(w);
    if (stall && !stalled) {
      stalled = true;
      ::usleep(useconds_t(std::atol(stall)) * 1000);
    }
  }
  if (::fsync(fd) != 0 || ::close(fd) != 0) {
    const std::string why = std::strerror(errno);
    ::unlink(tmp.c_str());
    throw OutputError(tmp.string() + ": cannot flush to disk: " + why);
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    const std::string why = std::strerror(errno);
    ::unlink(tmp.c_str());
    throw OutputError(path.string() + ": cannot replace with " + tmp.string() + ": " + why);
  }
  const int dir = ::open(path.parent_path().empty() ? "." : path.parent_path().c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dir >= 0) {
    ::fsync(dir);
    ::close(dir);
  }
}

// Resident set size of a process [MiB] from /proc/PID/status (VmRSS), or -1.
double rss_mib(const std::string& pid) {
  std::ifstream in("/proc/" + pid + "/status");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("VmRSS:", 0) == 0) return std::strtod(line.c_str() + 6, nullptr) / 1024.0;
  return -1;
}

std::string num(double v) {
  std::ostringstream out;
  out << std::setprecision(6) << v;
  return out.str();
}

double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

std::string hms(double s) {
  if (!std::isfinite(s) || s < 0) return "--:--:--";
  const long t = long(s + 0.5);
  char buf[32];
  std::snprintf(buf, sizeof buf, "%02ld:%02ld:%02ld", t / 3600, (t / 60) % 60, t % 60);
  return buf;
}

lbmdem::LatticeUnits units_of(const ResolvedScene& s) {
  lbmdem::LatticeUnits u;
  u.dx = s.fluid.dx;
  u.dt = s.fluid.dt;
  u.rho0 = s.fluid.rho0;
  u.origin = s.origin;
  return u;
}

// One server: a child process, a thread (inproc) or nothing (connected to one running elsewhere).
struct Server {
  std::string name;
  std::string endpoint;
  std::unique_ptr<ChildProcess> child;
  std::unique_ptr<ServerThread> thread;
  std::unique_ptr<lbmdem::Client> client;
  const std::int64_t* step = nullptr;  // the coordinator's current step, for messages

  void check_alive() const {
    if (g_signal) throw Interrupted{g_signal};
    if (child) {
      const std::string how = child->ended();
      if (!how.empty()) throw lbmdem::PeerError(name, *step, "process " + std::to_string(child->pid()) + " " + how);
    }
    if (thread) {
      const std::string why = thread->failed();
      if (!why.empty()) throw lbmdem::PeerError(name, *step, "server thread failed: " + why);
    }
  }

  pb::Envelope request(pb::Envelope env) {
    check_alive();
    env.set_step(env.step());
    return client->request(std::move(env));
  }

  // Asks the server to end, on a fresh socket (the old one may be waiting for a reply that will
  // never come), then makes sure it has: a child is terminated, a thread is left to end.
  void shutdown(std::ostream& log) {
    if (!endpoint.empty() && (!child || child->ended().empty())) {
      try {
        lbmdem::Client fresh(lbmdem::process_context(), name, endpoint, std::chrono::milliseconds(3000),
                             [this] { if (child && !child->ended().empty()) throw lbmdem::PeerError(name, *step, "ended"); });
        pb::Envelope env;
        env.set_step(*step);
        env.mutable_shutdown();
        fresh.request(env);
      } catch (const std::exception& e) {
        log << "coordinator: " << name << " did not acknowledge shutdown: " << e.what() << "\n";
      }
    }
    client.reset();
    if (child && !child->wait_exit(std::chrono::milliseconds(3000))) child->terminate();
    if (thread) thread->join_for(std::chrono::milliseconds(5000));
  }

  void kill_now() {
    if (child) child->terminate(std::chrono::milliseconds(1000));
  }
};

class CouplingRun {
 public:
  CouplingRun(const ResolvedScene& scene, const RunOptions& options, std::ostream& log)
      : s_(scene), opt_(options), log_(log) {}

  int execute();

 private:
  void start(Server& server, const std::string& role);
  void handshake(Server& server, const std::string& role);
  void setup_servers();
  void loop();
  std::int64_t next_event(std::int64_t n) const;
  void choose_coupling_path();
  void advance_direct();
  void check_dem_during_direct_steps() const;
  void write_outputs();
  double timeout_seconds() const { return opt_.timeout.value_or(s_.server_timeout); }
  void check_fluid_health(const pb::Health& h, std::int64_t step);
  void check_dem_reply(const pb::Envelope& reply, std::int64_t target);
  lbmdem::DemLimits dem_limits() const;
  std::string fluid_cause(double max_speed) const;
  std::string dem_cause() const;
  std::string worst_cell(std::int64_t step, bool speed);
  // " at cell (x, y, z)" of a lattice index, or "" for -1.
  std::string at_cell(std::int64_t cell) const {
    if (cell < 0) return "";
    const auto& f = s_.fluid;
    const std::int64_t x = cell % f.nx, y = (cell / f.nx) % f.ny, z = cell / (std::int64_t(f.nx) * f.ny);
    return " at cell (" + std::to_string(x) + ", " + std::to_string(y) + ", " + std::to_string(z) + ")";
  }
  std::string overlapping_pair(const pb::ParticleStates& p) const;
  void write_fields(std::int64_t step);
  void write_particles(std::int64_t step);
  void report(std::int64_t step);
  void write_summary(const std::string& status, const std::string& message);
  void end_servers();
  void write_checkpoint();
  void log_memory(std::int64_t step);
  void restore_servers(const ck::Checkpoint& c);
  void open_series(std::int64_t keep_through_step);
  // Wall time of the coupling loop (up to its end once it has ended: the servers' shutdown is
  // not part of the run's speed).
  double wall_seconds() const {
    const Clock::time_point end = loop_ended_ ? t_loop_end_ : Clock::now();
    return std::chrono::duration<double>(end - t_start_).count() + wall_offset_;
  }

  const ResolvedScene& s_;
  const RunOptions& opt_;
  std::ostream& log_;

  Server fluid_, dem_;
  std::int64_t step_ = 0;
  std::unique_ptr<RunWriter> writer_;
  bool output_began_ = false;  // the servers accepted the scene and the output was started
  std::ofstream series_;
  pb::ParticleStates states_;  // SI, latest from the DEM server
  pb::HydroLoads loads_;       // SI, latest from the fluid server
  pb::Health fluid_health_, dem_health_;
  std::vector<std::int64_t> contact_pairs_;  // id pairs at the last report step
  std::vector<Agglomerate> agglomerates() const;
  std::vector<double> last_ux_plane_;
  bool have_fluid_health_ = false;
  bool memory_logged_ = false;
  bool fluid_dem_client_ = false;  // the fluid server offers the direct path (capability dem_client)
  bool direct_ = false;            // this run couples over the direct path
  std::int64_t direct_target_ = -1;  // the target of the direct request in flight (-1: none)
  std::int64_t coupled_requests_ = 0;
  double link_codec_ = 0;          // the fluid server's codec time on the direct path

  Clock::time_point t_start_;
  double wall_offset_ = 0;  // wall time of the run before it was resumed
  // CPU time of the coupling's threads (summary.json): before this loop (a resumed run's), and
  // the readings at the loop's start.
  // Their time in output (fields, particles, checkpoints: the requests for the servers' data
  // and the writing) is output, not coupling.
  double coordinator_cpu_ = 0, messaging_cpu_ = 0, output_cpu_ = 0, output_messaging_ = 0;
  double loop_cpu_start_ = -1, loop_messaging_start_ = 0, loop_output_start_ = 0, loop_output_messaging_start_ = 0;
  std::vector<pid_t> run_processes_;  // this process and the servers' process trees (cpu_time.hpp)
  std::vector<pid_t> server_pids() const;
  // coordinator_cpu_ and messaging_cpu_ plus the running loop's share so far.
  std::pair<double, double> coupling_cpu_now() const noexcept;
  Clock::time_point t_loop_end_;
  bool loop_ended_ = false;
  double fluid_wait_ = 0, dem_wait_ = 0;  // wall time inside the advance requests
  double fluid_request_compute_ = 0;       // the fluid's compute inside them (not its deferred sweeps)
  // DEM compute that could run during the fluid's sweep: the fluid answered step n with its loads
  // before its sweep (completes_after_reply) and reports that sweep's time with step n + 1; the
  // DEM's step n ran while it went on, for at most the shorter of the two (an upper bound: the
  // hop to the DEM comes first, and on few cores the two share them).
  double dem_overlapped_ = 0;
  bool fluid_split_ = false;      // the latest fluid reply came before its sweep
  double split_dem_seconds_ = -1;  // DEM compute of that step, until the next fluid reply
  double fluid_seconds_ = 0, dem_seconds_ = 0, output_seconds_ = 0;
  double max_mach_ = 0, max_overlap_ = 0, max_particle_speed_ = 0;
  bool tty_ = false;
};

void CouplingRun::start(Server& server, const std::string& role) {
  server.name = role == "fluid" ? "fluid_server" : "dem_server";
  server.step = &step_;
  const std::string& given = role == "fluid" ? opt_.fluid_endpoint : opt_.dem_endpoint;
  const std::string& command = role == "fluid" ? opt_.fluid_command : opt_.dem_command;
  if (!given.empty()) {
    server.endpoint = given;
  } else if (opt_.transport == Transport::kInproc) {
    // A name never used before in this process: a run's CouplingRun may sit at the address of
    // the previous one, and ZeroMQ can lose a connect to an inproc name that was bound before
    // (seen: the second of two runs in one process waiting for hello forever).
    static std::atomic<std::uint64_t> inproc_runs{0};
    server.endpoint = "inproc://lbmdem-" + role + "-" + std::to_string(++inproc_runs);
    const std::string ep = server.endpoint;
    // The thread ends when the coordinator goes silent for long, so it never outlives a run.
    const auto idle = std::chrono::milliseconds(long(1000 * (opt_.timeout.value_or(s_.server_timeout) + 30)));
    if (role == "fluid")
      server.thread = std::make_unique<ServerThread>(server.name, [ep, idle] {
        set_time_slice(0);  // the default slice, not the coordinator's (its OpenMP threads inherit it)
        fluid_service::serve(lbmdem::process_context(), ep, idle);
      });
    else
      server.thread = std::make_unique<ServerThread>(server.name, [ep, idle, model = s_.dem.contact_model()] {
        dem_service::serve(lbmdem::process_context(), ep, model, idle);
      });
  } else {
    server.endpoint = opt_.transport == Transport::kTcp ? loopback_tcp_endpoint() : private_ipc_endpoint(role);
    const std::uint64_t slice = role == "dem" ? kShortSliceNs : 0;  // launch.hpp: short bursts, short slice
    if (!command.empty()) {
      std::string cmd = command;
      const auto at = cmd.find("{endpoint}");
      if (at == std::string::npos) throw InputError("--" + role + "-command must contain {endpoint}");
      cmd.replace(at, 10, server.endpoint);
      server.name = role == "fluid" ? "fluid process" : "DEM process";
      server.child = ChildProcess::shell(server.name, cmd, slice);
    } else {
      const std::string dir = opt_.server_dir.empty() ? executable_dir() : opt_.server_dir;
      std::vector<std::string> argv = {dir + "/" + server.name, "--bind", server.endpoint};
      if (role == "dem") argv.insert(argv.end(), {"--contact", s_.dem.contact_model()});
      server.child = ChildProcess::spawn(server.name, argv, slice);
    }
    log_ << "coordinator: started " << server.name << " (pid " << server.child->pid() << ") on " << server.endpoint
         << "\n";
  }
  const auto timeout = std::chrono::milliseconds(long(1000 * opt_.timeout.value_or(s_.server_timeout)));
  // On the direct path the fluid's requests also wait for the DEM: a DEM that dies is noticed then.
  server.client = std::make_unique<lbmdem::Client>(lbmdem::process_context(), server.name, server.endpoint, timeout,
                                                    [this, &server] {
                                                      server.check_alive();
                                                      if (direct_ && &server == &fluid_) check_dem_during_direct_steps();
                                                    });
}

void CouplingRun::handshake(Server& server, const std::string& role) {
  pb::Envelope hello;
  hello.mutable_hello()->set_client_name("coordinator");
  hello.mutable_hello()->set_client_version(LBMDEM_VERSION);
  const pb::Envelope reply = server.request(hello);
  if (!reply.has_capabilities())
    throw lbmdem::PeerError(server.name, 0, "answered hello without capabilities");
  const auto& caps = reply.capabilities();
  if (caps.role() != role)
    throw lbmdem::PeerError(server.name, 0, "is a '" + caps.role() + "' server, expected '" + role + "'");
  log_ << "coordinator: " << server.name << " is " << caps.server_name() << " " << caps.server_version() << "\n";
  if ((opt_.checkpoint_every > 0 || opt_.resume) && !caps.checkpoint())
    throw InputError(caps.server_name() + " " + caps.server_version() +
                     " cannot save or restore its state (capability checkpoint = false): " +
                     (opt_.resume ? "this run cannot be resumed with it" : "drop --checkpoint-every"));
  if (role == "fluid") {
    fluid_dem_client_ = caps.dem_client();
    if (s_.has_particles && !caps.particles_in_fluid())
      throw InputError(s_.file + ": particles in a fluid need the immersed moving boundary coupling, which " +
                       caps.server_name() + " " + caps.server_version() +
                       " does not provide (capability particles_in_fluid = false)");
    bool precision_ok = false;
    for (const auto& p : caps.precisions()) precision_ok |= p == s_.fluid.precision;
    if (!precision_ok) throw InputError(s_.file + ": " + caps.server_name() + " has no " + s_.fluid.precision +
                                        " precision");
  } else {
    bool model_ok = false;
    for (const auto& m : caps.contact_models()) model_ok |= m == s_.dem.contact_model();
    if (!model_ok)
      throw InputError(s_.file + ": contact model '" + s_.dem.contact_model() + "' is not offered by " +
                       caps.server_name());
    if (s_.dem.surface_energy() > 0 && !caps.adhesion())
      throw InputError(s_.file + ": surface energy > 0 but " + caps.server_name() + " has no adhesive model");
    if ((s_.periodic[0] || s_.periodic[1] || s_.periodic[2]) && !caps.periodic())
      throw InputError(s_.file + ": " + caps.server_name() + " does not support periodic boundaries");
    if (s_.dem.walls_size() > 0 && !caps.walls())
      throw InputError(s_.file + ": " + caps.server_name() + " does not support walls");
  }
}

void CouplingRun::setup_servers() {
  if (s_.has_fluid) {
    const auto& f = s_.fluid;
    pb::Envelope env;
    auto* fs = env.mutable_setup()->mutable_fluid();
    fs->set_nx(f.nx);
    fs->set_ny(f.ny);
    fs->set_nz(f.nz);
    fs->set_periodic_x(s_.periodic[0]);
    fs->set_periodic_y(s_.periodic[1]);
    fs->set_periodic_z(s_.periodic[2]);
    fs->set_tau(f.tau);
    for (double v : f.body_force) fs->add_body_force(v);
    for (double v : f.initial_velocity) fs->add_initial_velocity(v);
    if (!f.solid.empty()) fs->set_solid(std::string(f.solid.begin(), f.solid.end()));
    fs->set_precision(f.precision);
    fs->set_initial_density(1.0);
    fs->set_threads(f.threads);
    fs->set_solid_fraction(f.solid_fraction);
    fs->set_sampling_points(f.sampling_points);
    fluid_.request(env);
  }
  if (s_.has_particles) {
    pb::Envelope env;
    *env.mutable_setup()->mutable_dem() = s_.dem;
    dem_.request(env);
    states_ = s_.dem.particles();
  }
}

std::int64_t CouplingRun::next_event(std::int64_t n) const {
  auto next = [n](std::int64_t every) { return (n / every + 1) * every; };
  std::int64_t e = std::min<std::int64_t>(s_.steps, next(s_.report_interval));
  if (s_.has_fluid) e = std::min(e, next(s_.field_interval));
  if (s_.has_particles) e = std::min(e, next(s_.particle_interval));
  if (opt_.checkpoint_every > 0) e = std::min(e, next(opt_.checkpoint_every));
  if (s_.has_fluid) e = std::min(e, next(s_.check_interval));  // instability checks
  return e;
}

// Likely causes of a fluid instability, from the set-up (issue 6 part 1).
std::string CouplingRun::fluid_cause(double max_speed) const {
  constexpr double cs = 0.57735026918962576;
  const auto& f = s_.fluid;
  std::ostringstream c;
  c << "tau = " << f.tau << ", largest lattice speed " << max_speed << " (Mach " << max_speed / cs << ")";
  std::vector<std::string> why;
  // BGK's stable speed shrinks as tau -> 1/2 (the effective viscosity (tau - 1/2)/3 vanishes).
  if (f.tau < 0.55) why.push_back("tau too close to 1/2 for this velocity: raise tau (coarser dt) or lower the speed");
  if (max_speed > 0.1 || !std::isfinite(max_speed))
    why.push_back("Mach number too high: lower the pressure gradient / body force, or a smaller dt (dx)");
  if (s_.has_particles && s_.min_density_ratio > 0 && s_.min_density_ratio < 1.2)
    why.push_back("particles nearly as light as the fluid or lighter (density ratio " + num(s_.min_density_ratio) +
                  "): the explicit IMB coupling tolerates little added mass");
  if (why.empty()) why.push_back("the flow outgrew the limits: check the driving force and the scene's stability limits");
  c << "; likely cause: ";
  for (std::size_t i = 0; i < why.size(); ++i) c << (i ? "; or " : "") << why[i];
  return c.str();
}

// The cell where `quantity` (speed or density deviation) is worst, from a snapshot (only after a
// check failed, so its cost does not matter).
std::string CouplingRun::worst_cell(std::int64_t step, bool speed) {
  pb::Envelope env;
  env.set_step(step);
  env.mutable_snapshot_request()->set_fields(true);
  pb::Envelope reply;
  try {
    reply = fluid_.request(env);
  } catch (const lbmdem::PeerError&) {
    return "";
  }
  const auto& snap = reply.snapshot();
  const auto& f = s_.fluid;
  if (snap.density_size() != f.cells() || snap.velocity_size() != 3 * f.cells()) return "";
  std::int64_t worst = -1;
  double value = -1;
  for (std::int64_t c = 0; c < f.cells(); ++c) {
    if (!f.solid.empty() && f.solid[std::size_t(c)]) continue;
    double v;
    if (speed) {
      const double ux = snap.velocity(int(3 * c)), uy = snap.velocity(int(3 * c + 1)), uz = snap.velocity(int(3 * c + 2));
      v = std::sqrt(ux * ux + uy * uy + uz * uz);
    } else {
      v = std::abs(snap.density(int(c)) - 1.0);
    }
    if (!std::isfinite(v)) v = HUGE_VAL;
    if (v > value) value = v, worst = c;
  }
  if (worst < 0) return "";
  return at_cell(worst) + " [" + (speed ? "lattice speed " : "density deviation ") + num(value) + "]";
}

void CouplingRun::check_fluid_health(const pb::Health& h, std::int64_t step) {
  constexpr double cs = 0.57735026918962576;
  fluid_health_ = h;
  have_fluid_health_ = true;
  max_mach_ = std::max(max_mach_, h.max_speed() / cs);
  const std::string at = "fluid became unstable at step " + std::to_string(step) + ": ";
  if (!h.finite())
    throw Unstable(at + "non-finite populations" + at_cell(h.first_bad_index()) + "; " + fluid_cause(NAN));
  if (h.max_speed() > s_.max_lattice_speed)
    throw Unstable(at + "lattice speed " + num(h.max_speed()) + " above the limit " +
                   num(s_.max_lattice_speed) + " (stability.max_lattice_speed)" + worst_cell(step, true) +
                   "; " + fluid_cause(h.max_speed()));
  const double dev = std::max(std::abs(h.min_density() - 1.0), std::abs(h.max_density() - 1.0));
  if (dev > s_.max_density_deviation)
    throw Unstable(at + "density " + num(h.min_density()) + " .. " + num(h.max_density()) +
                   " (lattice units) deviates by more than " + num(s_.max_density_deviation) +
                   " (stability.max_density_deviation)" + worst_cell(step, false) + "; " + fluid_cause(h.max_speed()));
}

// The most overlapping pair of a reply (only after a check failed; O(N^2), so for N <= 20000).
std::string CouplingRun::overlapping_pair(const pb::ParticleStates& p) const {
  const int n = p.id_size();
  if (n > 20000) return "";
  double worst = 0;
  int wi = -1, wj = -1;
  for (int i = 0; i < n; ++i)
    for (int j = i + 1; j < n; ++j) {
      double d2 = 0;
      for (int a = 0; a < 3; ++a) {
        double d = p.position(3 * i + a) - p.position(3 * j + a);
        if (s_.periodic[a]) d -= s_.size[a] * std::round(d / s_.size[a]);
        d2 += d * d;
      }
      const double ri = p.radius(i), rj = p.radius(j);
      const double ratio = (ri + rj - std::sqrt(d2)) / std::min(ri, rj);
      if (ratio > worst) worst = ratio, wi = i, wj = j;
    }
  if (wi < 0) return "";
  return " between particles " + std::to_string(p.id(wi)) + " and " + std::to_string(p.id(wj));
}

// Likely causes of a particle instability.
std::string CouplingRun::dem_cause() const {
  std::vector<std::string> why;
  const double sub = s_.dt / s_.dem_substeps;
  if (s_.dem_contact_time > 0 && sub > s_.dem_contact_time / 20)
    why.push_back("the DEM step " + num(sub) + " s is " + num(sub / s_.dem_contact_time) +
                  " of the contact time sqrt(m_min/k_N) = " + num(s_.dem_contact_time) +
                  " s: too large for the stiffness (raise time.dem_substeps or lower the stiffness)");
  if (s_.has_fluid && s_.min_density_ratio > 0 && s_.min_density_ratio < 1.2)
    why.push_back("a particle lighter than the explicit coupling tolerates (particle/fluid density ratio " +
                  num(s_.min_density_ratio) + ")");
  if (why.empty()) why.push_back("loads beyond what the contact stiffness holds (raise the stiffness), or a DEM step too large");
  std::string out = "likely cause: ";
  for (std::size_t i = 0; i < why.size(); ++i) out += (i ? "; or " : "") + why[i];
  return out;
}

lbmdem::DemLimits CouplingRun::dem_limits() const {
  lbmdem::DemLimits l;
  l.substeps = s_.dem_substeps;
  l.max_overlap_ratio = s_.max_overlap;
  l.max_particle_speed = s_.max_particle_speed;
  return l;
}

void CouplingRun::check_dem_reply(const pb::Envelope& reply, std::int64_t target) {
  // DESIGN.md section 3, item 5: the reply's step, sub-step count and integer clock must match.
  // The rules are judge_dem_reply's (common/dem_step.hpp), which the direct path applies too.
  using V = lbmdem::DemVerdict;
  const int n = states_.id_size();
  const V verdict = lbmdem::judge_dem_reply(reply, target, n, dem_limits());
  if (verdict == V::kNoStates) throw lbmdem::PeerError(dem_.name, target, "answered advance without a state reply");
  const auto& a = reply.advanced();
  if (verdict == V::kWrongStep)
    throw lbmdem::PeerError(dem_.name, target, "reply is for step " + std::to_string(a.step()) + ", expected " +
                                                   std::to_string(target));
  if (verdict == V::kWrongSubsteps)
    throw lbmdem::PeerError(dem_.name, target, "took " + std::to_string(a.substeps_done()) + " sub-steps, expected " +
                                                   std::to_string(s_.dem_substeps));
  if (verdict == V::kWrongClock)
    throw lbmdem::PeerError(dem_.name, target, "clock at sub-step " + std::to_string(a.clock_substeps()) +
                                                   ", expected " + std::to_string(target * s_.dem_substeps));
  if (verdict == V::kWrongSizes) throw lbmdem::PeerError(dem_.name, target, "returned particle arrays of the wrong size");
  const auto& p = a.particles();
  const auto& h = a.health();
  max_overlap_ = std::max(max_overlap_, h.max_overlap_ratio());
  dem_health_ = h;
  const std::string at = "particles became unstable at step " + std::to_string(target) + ": ";
  auto id_at = [&](std::int64_t index) {
    return index >= 0 && index < p.id_size() ? "particle " + std::to_string(p.id(int(index))) : std::string("a particle");
  };
  if (verdict == V::kNotFinite)
    throw Unstable(at + id_at(h.first_bad_index()) + " has a non-finite state; " + dem_cause());
  if (verdict == V::kOverlap)
    throw Unstable(at + "an overlap of " + num(h.max_overlap_ratio()) + " radii, above the limit " +
                   num(s_.max_overlap) + " (stability.max_overlap)" + overlapping_pair(p) + "; " +
                   dem_cause());
  if (verdict == V::kSpeed) {
    std::int64_t fastest = -1;
    double v2max = -1;
    for (int i = 0; i < n; ++i) {
      const double v2 = p.velocity(3 * i) * p.velocity(3 * i) + p.velocity(3 * i + 1) * p.velocity(3 * i + 1) +
                        p.velocity(3 * i + 2) * p.velocity(3 * i + 2);
      if (v2 > v2max) v2max = v2, fastest = i;
    }
    throw Unstable(at + id_at(fastest) + " moves at " + num(h.max_speed()) + " m/s, above the limit " +
                   num(s_.max_particle_speed) + " m/s (stability.max_particle_speed)" +
                   (s_.has_fluid ? " (half a cell per coupling step)" : "") + "; " + dem_cause());
  }
}

void CouplingRun::write_fields(std::int64_t step) {
  const auto t0 = Clock::now();
  const double cpu0 = calling_thread_cpu_seconds(), messaging0 = messaging_cpu_seconds(run_processes_);
  pb::Envelope env;
  env.set_step(step);
  env.mutable_snapshot_request()->set_fields(true);
  const pb::Envelope reply = fluid_.request(env);
  const auto& snap = reply.snapshot();
  const auto& f = s_.fluid;
  const std::size_t cells = std::size_t(f.cells());
  if (snap.step() != step || snap.density_size() != std::int64_t(cells) || snap.velocity_size() != std::int64_t(3 * cells))
    throw lbmdem::PeerError(fluid_.name, step, "snapshot of the wrong step or size");
  FieldFrame frame;
  frame.step = step;
  frame.time = step * s_.dt;
  frame.density.resize(cells);
  frame.velocity.resize(3 * cells);
  const double u_scale = f.dx / f.dt;
  for (std::size_t i = 0; i < cells; ++i) {
    const double rho = snap.density(int(i));
    if (!std::isfinite(rho)) throw Unstable("non-finite density in the fluid snapshot at step " + std::to_string(step));
    frame.density[i] = rho * f.rho0;
  }
  for (std::size_t i = 0; i < 3 * cells; ++i) {
    const double u = snap.velocity(int(i));
    if (!std::isfinite(u)) throw Unstable("non-finite velocity in the fluid snapshot at step " + std::to_string(step));
    frame.velocity[i] = u * u_scale;
  }
  frame.solid_fraction.assign(snap.solid_fraction().begin(), snap.solid_fraction().end());
  if (frame.solid_fraction.size() != cells) frame.solid_fraction.assign(cells, 0.0);
  if (s_.duct_error_plane) {
    const int i = *s_.duct_error_plane;
    last_ux_plane_.assign(std::size_t(f.ny) * f.nz, 0.0);
    for (int z = 0; z < f.nz; ++z)
      for (int y = 0; y < f.ny; ++y)
        last_ux_plane_[std::size_t(z) * f.ny + y] = frame.velocity[3 * ((std::size_t(z) * f.ny + y) * f.nx + i)];
  }
  writer_->write_fields(frame);
  output_seconds_ += seconds_since(t0);
  output_cpu_ += calling_thread_cpu_seconds() - cpu0;
  output_messaging_ += messaging_cpu_seconds(run_processes_) - messaging0;
}

void CouplingRun::write_particles(std::int64_t step) {
  const auto t0 = Clock::now();
  const double cpu0 = calling_thread_cpu_seconds(), messaging0 = messaging_cpu_seconds(run_processes_);
  ParticleFrame frame;
  frame.step = step;
  frame.time = step * s_.dt;
  const int n = states_.id_size();
  frame.id.assign(states_.id().begin(), states_.id().end());
  frame.radius.assign(states_.radius().begin(), states_.radius().end());
  frame.position.assign(states_.position().begin(), states_.position().end());
  frame.velocity.assign(states_.velocity().begin(), states_.velocity().end());
  frame.angular_velocity.assign(states_.angular_velocity().begin(), states_.angular_velocity().end());
  frame.angular_velocity.resize(3 * std::size_t(n), 0.0);
  frame.velocity.resize(3 * std::size_t(n), 0.0);
  frame.contact_force.assign(states_.contact_force().begin(), states_.contact_force().end());
  frame.contact_force.resize(3 * std::size_t(n), 0.0);
  frame.hydro_force.assign(loads_.force().begin(), loads_.force().end());
  frame.hydro_force.resize(3 * std::size_t(n), 0.0);
  frame.hydro_torque.assign(loads_.torque().begin(), loads_.torque().end());
  frame.hydro_torque.resize(3 * std::size_t(n), 0.0);
  writer_->write_particles(frame);
  output_seconds_ += seconds_since(t0);
  output_cpu_ += calling_thread_cpu_seconds() - cpu0;
  output_messaging_ += messaging_cpu_seconds(run_processes_) - messaging0;
}

std::vector<Agglomerate> CouplingRun::agglomerates() const {
  std::vector<std::int64_t> ids(states_.id().begin(), states_.id().end());
  std::vector<double> pos(states_.position().begin(), states_.position().end());
  auto groups = find_agglomerates(ids, pos, contact_pairs_, s_.size, s_.periodic);
  for (auto& g : groups)  // back into the box
    for (int a = 0; a < 3; ++a)
      if (s_.periodic[a]) g.centre[a] -= s_.size[a] * std::floor((g.centre[a] - s_.origin[a]) / s_.size[a]);
  return groups;
}

void CouplingRun::report(std::int64_t step) {
  const double wall = wall_seconds();
  const double mlups = s_.has_fluid && wall > 0 ? double(s_.fluid.cells()) * step / wall / 1e6 : 0;
  const double u_scale = s_.has_fluid ? s_.fluid.dx / s_.fluid.dt : 0;
  double ux = 0, uy = 0, uz = 0;
  if (have_fluid_health_ && fluid_health_.mean_velocity_size() == 3) {
    ux = fluid_health_.mean_velocity(0) * u_scale;
    uy = fluid_health_.mean_velocity(1) * u_scale;
    uz = fluid_health_.mean_velocity(2) * u_scale;
  }
  const int n = states_.id_size();
  std::int64_t agglomerate_count = 0, largest = n > 0 ? 1 : 0;
  if (s_.has_particles) {
    const auto groups = agglomerates();
    for (const auto& g : groups) agglomerate_count += g.ids.size() > 1;
    if (!groups.empty()) largest = std::int64_t(groups.front().ids.size());
  }
  double pvx = 0, pvy = 0, pvz = 0, px = 0, py = 0, pz = 0;
  for (int i = 0; i < n; ++i) {
    pvx += states_.velocity(3 * i) / n;
    pvy += states_.velocity(3 * i + 1) / n;
    pvz += states_.velocity(3 * i + 2) / n;
    px += states_.position(3 * i) / n;
    py += states_.position(3 * i + 1) / n;
    pz += states_.position(3 * i + 2) / n;
  }
  series_ << step << ',' << step * s_.dt << ',' << ux << ',' << uy << ',' << uz << ','
          << (have_fluid_health_ ? fluid_health_.max_speed() * u_scale : 0.0) << ',' << n << ',' << px << ',' << py
          << ',' << pz << ',' << pvx << ',' << pvy << ',' << pvz << ',' << dem_health_.kinetic_energy() << ',' << dem_health_.max_overlap_ratio() << ','
          << agglomerate_count << ',' << largest << ',' << wall << ',' << mlups << '\n';
  series_.flush();
  if (!series_) throw OutputError((opt_.out_dir / "series.csv").string() + ": write failed");
  if (!opt_.progress) return;
  const double eta = step > 0 ? wall / step * (s_.steps - step) : NAN;
  std::ostringstream line;
  line << "step " << step << "/" << s_.steps << "  t = " << std::setprecision(4) << step * s_.dt << " s";
  if (s_.has_fluid) line << "  " << std::setprecision(4) << mlups << " MLUPS  u_mean = " << ux << " m/s";
  if (s_.has_particles) line << "  particles " << n;
  line << "  ETA " << hms(eta);
  if (tty_)
    std::cerr << "\r" << line.str() << "\033[K" << std::flush;
  else
    std::cerr << line.str() << "\n";
}

std::vector<pid_t> CouplingRun::server_pids() const {
  std::vector<pid_t> pids;
  for (const Server* server : {&fluid_, &dem_})
    if (server->child) pids.push_back(server->child->pid());
  return pids;
}

std::pair<double, double> CouplingRun::coupling_cpu_now() const noexcept {
  if (loop_cpu_start_ < 0) return {coordinator_cpu_, messaging_cpu_};
  return {coordinator_cpu_ + calling_thread_cpu_seconds() - loop_cpu_start_ - (output_cpu_ - loop_output_start_),
          messaging_cpu_ + messaging_cpu_seconds(run_processes_) - loop_messaging_start_ -
              (output_messaging_ - loop_output_messaging_start_)};
}

// Hub or direct (RunOptions::coupling). The fluid server connects to the DEM server's endpoint
// itself on the direct path, so that endpoint must be one it can reach: an inproc:// one only
// from a thread of this process; servers given by endpoint (--fluid, --dem) may run on hosts
// that do not reach each other, so auto takes the direct path only for servers it started.
void CouplingRun::choose_coupling_path() {
  direct_ = false;
  if (!s_.has_fluid || !s_.has_particles) return;
  if (opt_.coupling == CouplingPath::kHub) {
    log_ << "coordinator: coupling over the hub (--coupling hub)\n";
    return;
  }
  std::string why_not;
  if (!fluid_dem_client_)
    why_not = fluid_.name + " does not offer it (capability dem_client = false)";
  else if (dem_.endpoint.rfind("inproc://", 0) == 0 && !fluid_.thread)
    why_not = "the DEM server's endpoint " + dem_.endpoint + " is inproc:// and the fluid server is not a thread of the coordinator";
  else if (opt_.coupling == CouplingPath::kAuto && (!opt_.fluid_endpoint.empty() || !opt_.dem_endpoint.empty()))
    why_not = "servers given by endpoint (--fluid, --dem) may not reach each other; --coupling direct to use it";
  else if (!(timeout_seconds() >= lbmdem::kDemLinkShortestTimeout && timeout_seconds() <= lbmdem::kDemLinkLongestWait))
    why_not = "the server timeout " + num(timeout_seconds()) + " s is outside the direct path's " +
              num(lbmdem::kDemLinkShortestTimeout) + " to " + num(lbmdem::kDemLinkLongestWait) + " s";
  if (why_not.empty()) {
    direct_ = true;
  } else if (opt_.coupling == CouplingPath::kDirect) {
    throw InputError("--coupling direct: " + why_not);
  }
  log_ << "coordinator: coupling over the " << (direct_ ? "direct path (the fluid server is the DEM's client)" : "hub")
       << (direct_ ? "" : " (no direct path: " + why_not + ")") << "\n";
}

// While the fluid server runs direct steps the DEM is its peer, not the coordinator's: a DEM
// that has died is noticed here, at some step of the request in flight.
void CouplingRun::check_dem_during_direct_steps() const {
  try {
    dem_.check_alive();
  } catch (const lbmdem::PeerError& e) {
    if (direct_target_ < 0) throw;
    throw lbmdem::PeerError(e.server(), step_ + 1,
                            e.detail() + " (during the fluid server's steps " + std::to_string(step_ + 1) + " to " +
                                std::to_string(direct_target_) + ")");
  }
}

// The direct path: one request takes the fluid server to the next event, the fluid server
// exchanging loads and states with the DEM server at every step in between (fluid_service.cpp,
// on_coupled_advance). It judges each DEM reply as check_dem_reply does (judge_dem_reply), only
// to stop early; the last reply comes back here and is checked here, with this loop's messages.
void CouplingRun::advance_direct() {
  const std::int64_t target = next_event(step_);
  direct_target_ = target;
  pb::Envelope env;
  env.set_step(target);
  auto* adv = env.mutable_advance();
  adv->set_steps(target - step_);
  adv->set_health(true);  // the target is an event
  const lbmdem::LatticeUnits units = units_of(s_);
  *adv->mutable_particles() = lbmdem::states_to_lattice(states_, units);
  auto* link = adv->mutable_dem_link();
  link->set_endpoint(dem_.endpoint);
  link->set_dx(units.dx);
  link->set_dt(units.dt);
  link->set_rho0(units.rho0);
  for (double o : units.origin) link->add_origin(o);
  const lbmdem::DemLimits limits = dem_limits();  // the rules check_dem_reply applies
  link->set_substeps(limits.substeps);
  link->set_timeout_seconds(timeout_seconds());
  link->set_max_overlap_ratio(limits.max_overlap_ratio);
  link->set_max_particle_speed(limits.max_particle_speed);
  link->set_batch_seconds(opt_.direct_batch_seconds);
  link->set_contacts_at_end(true);  // contact pairs at report and output steps
  // The fluid's reply is due within the batch time + its last step + one DEM wait (each up to
  // the timeout): twice the timeout, the batch time and a margin.
  const auto timeout = std::chrono::milliseconds(long(1000 * timeout_seconds()));
  fluid_.client->set_timeout(2 * timeout + std::chrono::milliseconds(long(1000 * opt_.direct_batch_seconds)) +
                             std::max(std::chrono::milliseconds(1000), timeout / 10));
  const auto t_req = Clock::now();
  pb::Envelope reply;
  try {
    reply = fluid_.request(env);
  } catch (...) {
    fluid_.client->set_timeout(timeout);
    direct_target_ = -1;
    throw;
  }
  fluid_.client->set_timeout(timeout);
  direct_target_ = -1;
  fluid_wait_ += seconds_since(t_req);
  ++coupled_requests_;
  const auto& a = reply.advanced();
  const auto& c = a.coupled();
  const std::int64_t reached = a.step();
  if (!reply.has_advanced() || !a.has_coupled() || reached < step_ || reached > target ||
      (reached == step_ && c.fluid_failure().empty()))
    throw lbmdem::PeerError(fluid_.name, target,
                            "reply to a coupled advance is for step " + std::to_string(reached) + ", expected " +
                                std::to_string(step_ + 1) + " to " + std::to_string(target));
  fluid_seconds_ += a.compute_seconds();
  // The request's wall time that is neither the fluid's compute nor its waits for the DEM and
  // codec work for it: the coordinator <-> fluid hop (fluid_wait_overhead_seconds).
  fluid_request_compute_ += a.compute_seconds() - a.deferred_seconds() + c.dem_wait_seconds() + c.codec_seconds();
  dem_seconds_ += c.dem_compute_seconds();
  dem_wait_ += c.dem_wait_seconds();
  dem_overlapped_ += c.dem_overlapped_seconds();
  link_codec_ += c.codec_seconds();
  // What the hub has taken in by the time it comes to the DEM's last reply `dem`: the replies
  // before it (their maxima, the latest one's health). Then `dem` is taken as the hub takes a
  // reply: checked (its overlap and health counted), its states and their speed.
  max_overlap_ = std::max(max_overlap_, c.max_overlap_ratio());
  max_particle_speed_ = std::max(max_particle_speed_, c.max_particle_speed());
  if (c.has_previous_health()) dem_health_ = c.previous_health();
  loads_ = c.loads();  // those of step `reached`, as on the hub whatever follows
  auto take_dem = [&](std::int64_t at) {
    pb::Envelope dem_reply;
    dem_reply.set_step(c.dem_step());
    if (c.has_dem()) *dem_reply.mutable_advanced() = c.dem();
    check_dem_reply(dem_reply, at);  // 5. refuse a reply whose step, sub-steps or clock differ
    states_ = c.dem().particles();
    max_particle_speed_ = std::max(max_particle_speed_, lbmdem::max_particle_speed(states_));
  };
  if (!c.dem_failure().empty()) {  // the DEM's request of step `reached` failed; `dem` is step reached - 1's
    step_ = reached - 1;
    if (c.has_dem()) take_dem(reached - 1);
    if (reached == target) check_fluid_health(a.health(), target);  // the hub checks it first
    throw lbmdem::PeerError(dem_.name, reached, c.dem_failure());
  }
  if (!c.fluid_failure().empty()) {  // step `reached` was completed by both; the fluid failed in the next
    step_ = reached;
    if (c.has_dem()) take_dem(reached);
    throw lbmdem::PeerError(fluid_.name, reached + 1, "error reply: " + c.fluid_failure());
  }
  step_ = reached - 1;  // until step `reached` passes the hub's checks
  if (reached == target) check_fluid_health(a.health(), target);
  take_dem(reached);
  if (reached == target) contact_pairs_.assign(c.dem().contact_pairs().begin(), c.dem().contact_pairs().end());
  step_ = reached;
}

void CouplingRun::loop() {
  t_start_ = Clock::now();
  run_processes_ = process_trees(server_pids());
  loop_cpu_start_ = calling_thread_cpu_seconds();
  loop_messaging_start_ = messaging_cpu_seconds(run_processes_);
  loop_output_start_ = output_cpu_;
  loop_output_messaging_start_ = output_messaging_;
  if (s_.write_initial && !opt_.resume) {
    if (s_.has_fluid) write_fields(0);
    if (s_.has_particles) write_particles(0);
  }
  while (step_ < s_.steps) {
    if (g_signal) throw Interrupted{g_signal};
    if (direct_) {
      advance_direct();
      write_outputs();
      continue;
    }
    // Without particles the fluid needs no per-step exchange: advance straight to the next event.
    const std::int64_t target = s_.has_particles ? step_ + 1 : next_event(step_);
    const bool event = target == next_event(step_);
    // 1-2. particle states at t_n to the fluid; hydrodynamic loads back.
    if (s_.has_fluid) {
      pb::Envelope env;
      env.set_step(target);
      auto* adv = env.mutable_advance();
      adv->set_steps(target - step_);
      adv->set_health(event);
      if (s_.has_particles) *adv->mutable_particles() = lbmdem::states_to_lattice(states_, units_of(s_));
      const auto t_req = Clock::now();
      const pb::Envelope reply = fluid_.request(env);
      fluid_wait_ += seconds_since(t_req);
      if (!reply.has_advanced() || reply.advanced().step() != target)
        throw lbmdem::PeerError(fluid_.name, target,
                                "reply is for step " + std::to_string(reply.advanced().step()) + ", expected " +
                                    std::to_string(target));
      fluid_seconds_ += reply.advanced().compute_seconds();
      fluid_request_compute_ += reply.advanced().compute_seconds() - reply.advanced().deferred_seconds();
      if (split_dem_seconds_ >= 0) dem_overlapped_ += std::min(split_dem_seconds_, reply.advanced().deferred_seconds());
      split_dem_seconds_ = -1;
      fluid_split_ = reply.advanced().completes_after_reply();
      if (event) check_fluid_health(reply.advanced().health(), target);
      if (s_.has_particles) {
        const auto& l = reply.advanced().loads();
        const int n = states_.id_size();
        ++coupled_requests_;
        if (l.id_size() != n || l.force_size() != 3 * n || l.torque_size() != 3 * n)
          throw lbmdem::PeerError(fluid_.name, target, "returned hydrodynamic loads for " +
                                                           std::to_string(l.id_size()) + " particles, expected " +
                                                           std::to_string(n));
        loads_ = lbmdem::loads_to_si(l, units_of(s_));
      }
    }
    // 3-4. DEM advances exactly dem_substeps sub-steps with the loads held constant.
    if (s_.has_particles) {
      // contact pairs only at report and output steps
      pb::Envelope env = lbmdem::dem_advance_request(target, s_.dem_substeps, event, loads_);
      const auto t_req = Clock::now();
      const pb::Envelope reply = dem_.request(env);
      dem_wait_ += seconds_since(t_req);
      check_dem_reply(reply, target);  // 5. refuse a reply whose step, sub-steps or clock differ
      dem_seconds_ += reply.advanced().compute_seconds();
      if (fluid_split_) split_dem_seconds_ = reply.advanced().compute_seconds();
      states_ = reply.advanced().particles();
      if (event) contact_pairs_.assign(reply.advanced().contact_pairs().begin(), reply.advanced().contact_pairs().end());
      max_particle_speed_ = std::max(max_particle_speed_, lbmdem::max_particle_speed(states_));
    }
    step_ = target;
    write_outputs();
  }
  if (tty_ && opt_.progress) std::cerr << "\n";
}

// What is due at step_: field and particle frames, the report, a checkpoint.
void CouplingRun::write_outputs() {
  if (s_.has_fluid && step_ % s_.field_interval == 0) write_fields(step_);
  if (s_.has_particles && step_ % s_.particle_interval == 0) write_particles(step_);
  if (step_ % s_.report_interval == 0 || step_ == s_.steps) {
    report(step_);
    if (!memory_logged_) log_memory(step_), memory_logged_ = true;
  }
  if (opt_.checkpoint_every > 0 && step_ % opt_.checkpoint_every == 0 && step_ < s_.steps) write_checkpoint();
}

void CouplingRun::write_summary(const std::string& status, const std::string& message) {
  lbmdem::summary::Summary sum;
  sum.set_scene_name(s_.name);
  sum.set_status(status);
  sum.set_message(message);
  sum.set_steps(step_);
  sum.set_simulated_time(step_ * s_.dt);
  const double wall = wall_seconds();
  sum.set_wall_seconds(wall);
  if (s_.has_fluid) {
    sum.set_fluid_cells(s_.fluid.cells());
    sum.set_mlups(wall > 0 ? double(s_.fluid.cells()) * step_ / wall / 1e6 : 0);
    const double u_scale = s_.fluid.dx / s_.fluid.dt;
    if (fluid_health_.mean_velocity_size() == 3) {
      sum.set_mean_velocity_x(fluid_health_.mean_velocity(0) * u_scale);
      sum.set_mean_velocity_y(fluid_health_.mean_velocity(1) * u_scale);
      sum.set_mean_velocity_z(fluid_health_.mean_velocity(2) * u_scale);
    }
  }
  sum.set_particles(states_.id_size());
  sum.set_dem_substeps_total(s_.has_particles ? step_ * s_.dem_substeps : 0);
  sum.set_fluid_seconds(fluid_seconds_);
  sum.set_dem_seconds(dem_seconds_);
  sum.set_output_seconds(output_seconds_);
  sum.set_coupling_seconds(std::max(0.0, wall - fluid_seconds_ - (dem_seconds_ - dem_overlapped_) - output_seconds_));
  sum.set_dem_overlapped_seconds(dem_overlapped_);
  sum.set_coordinator_cpu_seconds(coordinator_cpu_);
  sum.set_messaging_cpu_seconds(messaging_cpu_);
  if (s_.has_fluid && s_.has_particles) sum.set_coupling(direct_ ? "direct" : "hub");
  sum.set_link_codec_seconds(link_codec_);
  sum.set_coupled_requests(coupled_requests_);
  sum.set_fluid_wait_overhead_seconds(std::max(0.0, fluid_wait_ - fluid_request_compute_));
  sum.set_dem_wait_overhead_seconds(std::max(0.0, dem_wait_ - dem_seconds_));
  sum.set_max_mach(max_mach_);
  sum.set_max_overlap_ratio(max_overlap_);
  sum.set_kinetic_energy(dem_health_.kinetic_energy());
  sum.set_max_particle_speed(max_particle_speed_);
  if (s_.has_particles && status == "done") {
    std::int64_t singles = 0;
    for (const auto& g : agglomerates()) {
      if (g.ids.size() < 2) {
        ++singles;
        continue;
      }
      auto* a = sum.add_agglomerates();
      a->set_size(std::int64_t(g.ids.size()));
      for (double c : g.centre) a->add_centre(c);
      for (auto id : g.ids) a->add_ids(id);
    }
    sum.set_agglomerate_count(sum.agglomerates_size());
    sum.set_single_particles(singles);
  }
  if (s_.duct_error_plane && !last_ux_plane_.empty() && status == "done") {
    const double g_over_mu = s_.fluid.pressure_gradient[0] / (s_.fluid.rho0 * s_.fluid.nu);
    const DuctComparison c = compare_duct(last_ux_plane_, s_.fluid.ny, s_.fluid.nz, s_.fluid.dx, g_over_mu);
    sum.set_duct_l2_error(c.l2_error);
    sum.set_duct_max_velocity(c.max_velocity);
    sum.set_duct_exact_max_velocity(c.exact_max_velocity);
    log_ << "coordinator: duct cross-section x = " << *s_.duct_error_plane << ": relative L2 error of u_x "
         << c.l2_error << ", u_max " << c.max_velocity << " m/s (exact " << c.exact_max_velocity << ")\n";
  }
  std::string json;
  google::protobuf::util::JsonPrintOptions po;
  po.add_whitespace = true;
  po.always_print_primitive_fields = true;
  po.preserve_proto_field_names = true;
  (void)google::protobuf::util::MessageToJsonString(sum, &json, po);
  write_atomically(opt_.out_dir / "summary.json", json);  // a reader never sees half a summary
}

// Memory of the run's processes, logged at the first report and at the end, so that a long run
// shows whether its footprint stays flat.
void CouplingRun::log_memory(std::int64_t step) {
  std::ostringstream out;
  out << std::fixed << std::setprecision(1) << "coordinator: memory at step " << step << ": coordinator "
      << rss_mib("self") << " MiB";
  for (const Server* server : {&fluid_, &dem_})
    if (server->child) out << ", " << server->name << " " << rss_mib(std::to_string(server->child->pid())) << " MiB";
  log_ << out.str() << " (resident)\n";
}

// The complete state at the end of step_: each server's own bytes and the coordinator's part.
void CouplingRun::write_checkpoint() {
  const auto t0 = Clock::now();
  const double cpu0 = calling_thread_cpu_seconds(), messaging0 = messaging_cpu_seconds(run_processes_);
  ck::Checkpoint c;
  c.set_format_version(1);
  auto* co = c.mutable_coordinator();
  co->set_step(step_);
  co->set_scene_file(s_.file);
  co->set_scene_text(s_.text);
  *co->mutable_states() = states_;
  *co->mutable_loads() = loads_;
  co->mutable_contact_pairs()->Assign(contact_pairs_.begin(), contact_pairs_.end());
  co->set_checkpoint_every(opt_.checkpoint_every);
  co->set_max_mach(max_mach_);
  co->set_max_overlap(max_overlap_);
  co->set_max_particle_speed(max_particle_speed_);
  co->set_fluid_seconds(fluid_seconds_);
  co->set_dem_seconds(dem_seconds_);
  co->set_dem_overlapped_seconds(dem_overlapped_);
  {
    const auto [coordinator_cpu, messaging_cpu] = coupling_cpu_now();
    co->set_coordinator_cpu_seconds(coordinator_cpu);
    co->set_messaging_cpu_seconds(messaging_cpu);
  }
  co->set_link_codec_seconds(link_codec_);
  co->set_coupled_requests(coupled_requests_);
  co->set_output_seconds(output_seconds_);
  co->set_wall_seconds(wall_seconds());
  if (s_.has_fluid) co->set_precision(s_.fluid.precision);
  if (s_.has_particles) co->set_dem_contact_model(s_.dem.contact_model());
  auto fetch = [&](Server& server, std::string* out) {
    pb::Envelope env;
    env.set_step(step_);
    env.mutable_checkpoint_request();
    pb::Envelope reply = server.request(env);
    if (!reply.has_server_state() || reply.server_state().step() != step_)
      throw lbmdem::PeerError(server.name, step_, "answered the checkpoint request without its state at this step");
    *out = std::move(*reply.mutable_server_state()->mutable_state());
  };
  if (s_.has_fluid) fetch(fluid_, c.mutable_fluid());
  if (s_.has_particles) fetch(dem_, c.mutable_dem());
  std::string bytes;
  if (!c.SerializeToString(&bytes)) throw OutputError("checkpoint at step " + std::to_string(step_) + " exceeds 2 GiB");
  write_atomically(checkpoint_path(opt_.out_dir), bytes, /*stall_hook=*/true);
  output_seconds_ += seconds_since(t0);
  output_cpu_ += calling_thread_cpu_seconds() - cpu0;
  output_messaging_ += messaging_cpu_seconds(run_processes_) - messaging0;
  if (!tty_ || !opt_.progress)
    log_ << "coordinator: checkpoint at step " << step_ << " (" << bytes.size() / 1048576.0 << " MiB)\n";
}

// Resume: each server gets its state back (after its set-up), the coordinator its own.
void CouplingRun::restore_servers(const ck::Checkpoint& c) {
  const auto& co = c.coordinator();
  auto give = [&](Server& server, const std::string& state) {
    pb::Envelope env;
    env.set_step(co.step());
    env.mutable_restore()->set_state(state);
    const pb::Envelope reply = server.request(env);
    if (reply.step() != co.step())
      throw lbmdem::PeerError(server.name, co.step(), "restored to step " + std::to_string(reply.step()));
  };
  if (s_.has_fluid) give(fluid_, c.fluid());
  if (s_.has_particles) give(dem_, c.dem());
  step_ = co.step();
  states_ = co.states();
  loads_ = co.loads();
  contact_pairs_.assign(co.contact_pairs().begin(), co.contact_pairs().end());
  max_mach_ = co.max_mach();
  max_overlap_ = co.max_overlap();
  max_particle_speed_ = co.max_particle_speed();
  fluid_seconds_ = co.fluid_seconds();
  dem_seconds_ = co.dem_seconds();
  dem_overlapped_ = co.dem_overlapped_seconds();
  coordinator_cpu_ = co.coordinator_cpu_seconds();
  messaging_cpu_ = co.messaging_cpu_seconds();
  link_codec_ = co.link_codec_seconds();
  coupled_requests_ = co.coupled_requests();
  output_seconds_ = co.output_seconds();
  wall_offset_ = co.wall_seconds();
  log_ << "coordinator: resumed at step " << step_ << " of " << s_.steps << "\n";
}

// series.csv: new, or on resume the rows up to the checkpoint's step kept and the later ones
// (which the resumed run writes again) dropped.
void CouplingRun::open_series(std::int64_t keep_through_step) {
  const auto path = opt_.out_dir / "series.csv";
  const char* header =
      "step,time,mean_ux,mean_uy,mean_uz,max_fluid_speed,particles,mean_x,mean_y,mean_z,mean_vx,mean_vy,mean_vz,"
      "kinetic_energy,max_overlap_ratio,agglomerates,largest_agglomerate,wall_seconds,mlups\n";
  std::string kept = header;
  if (keep_through_step >= 0) {
    std::ifstream in(path);
    std::string line;
    bool first = true;
    while (std::getline(in, line)) {
      if (first) {
        first = false;
        continue;
      }
      char* end = nullptr;
      const long long step = std::strtoll(line.c_str(), &end, 10);
      if (end && *end == ',' && step <= keep_through_step) kept += line + "\n";
    }
  }
  series_.open(path, std::ios::trunc);
  if (!series_) throw OutputError(path.string() + ": cannot write");
  series_ << kept;
  series_ << std::setprecision(10);
}

void CouplingRun::end_servers() {
  fluid_.shutdown(log_);
  dem_.shutdown(log_);
  fluid_.endpoint.clear();  // done: a second call does nothing
  dem_.endpoint.clear();
}

int CouplingRun::execute() {
  tty_ = isatty(2);
  t_start_ = Clock::now();
  std::string status = "done", message;
  int code = kExitDone;
  struct sigaction sa {};
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  struct sigaction old_int {}, old_term {};
  sigaction(SIGINT, &sa, &old_int);
  sigaction(SIGTERM, &sa, &old_term);
  g_signal = 0;
  try {
    check_output_dir(opt_.out_dir);  // before any server starts: an unusable --out is bad input
    constexpr double kCheckpointLimit = 2.0 * 1024 * 1024 * 1024 - 64.0 * 1024 * 1024;  // protobuf's 2 GiB
    if (opt_.checkpoint_every > 0 && s_.has_fluid && double(s_.fluid.cells()) * 19 * 8 > kCheckpointLimit)
      throw InputError(s_.file + ": a checkpoint of " + std::to_string(s_.fluid.cells()) +
                       " cells would exceed 2 GiB; --checkpoint-every is limited to about 14 million cells");
    // Scenes without particles start no DEM server; scenes without fluid start no fluid server.
    if (s_.has_fluid) start(fluid_, "fluid");
    if (s_.has_particles) start(dem_, "dem");
    if (s_.has_fluid) handshake(fluid_, "fluid");
    if (s_.has_particles) handshake(dem_, "dem");
    choose_coupling_path();
    // Output only once both servers have accepted the scene (RunWriter creates the directory).
    RunAttributes attr;
    attr.dt = s_.dt;
    attr.dem_substeps = s_.dem_substeps;
    attr.origin = s_.origin;
    attr.scene_text = s_.text;
    if (s_.has_fluid) {
      attr.dx = s_.fluid.dx;
      attr.rho0 = s_.fluid.rho0;
      attr.nx = s_.fluid.nx;
      attr.ny = s_.fluid.ny;
      attr.nz = s_.fluid.nz;
    }
    const std::int64_t resume_step = opt_.resume ? opt_.resume->checkpoint.coordinator().step() : -1;
    output_began_ = true;
    if (opt_.resume) {
      writer_ = std::make_unique<RunWriter>(opt_.out_dir, attr, resume_step);
      for (const auto& note : writer_->notes()) log_ << "coordinator: warning: " << note << "\n";
    } else {
      writer_ = std::make_unique<RunWriter>(opt_.out_dir, attr);
    }
    {
      // A summary left by an earlier run in this directory would describe that run until this
      // one writes its own: remove it now.
      std::error_code ec;
      std::filesystem::remove(opt_.out_dir / "summary.json", ec);
    }
    open_series(resume_step);
    setup_servers();
    if (opt_.resume) restore_servers(opt_.resume->checkpoint);
    loop();
    t_loop_end_ = Clock::now();
    loop_ended_ = true;
    std::tie(coordinator_cpu_, messaging_cpu_) = coupling_cpu_now();  // while the servers still run
    loop_cpu_start_ = -1;
    log_memory(step_);
    end_servers();
  } catch (const Interrupted& i) {
    status = "interrupted";
    message = std::string("interrupted by signal ") + strsignal(i.signal) + " at step " + std::to_string(step_);
    code = kExitInterrupted;
  } catch (const InputError& e) {
    status = "bad_input";
    message = e.what();
    code = kExitBadInput;
  } catch (const lbmdem::PeerError& e) {
    status = "server_failed";
    message = e.what();
    code = kExitServerFailed;
  } catch (const Unstable& e) {
    status = "unstable";
    message = e.what();
    code = kExitUnstable;
  } catch (const OutputError& e) {
    status = "output_failed";
    message = e.what();
    code = kExitOutputFailed;
  }
  if (code != kExitDone) {
    if (loop_cpu_start_ >= 0) {  // ended inside the loop: its coupling CPU up to here
      std::tie(coordinator_cpu_, messaging_cpu_) = coupling_cpu_now();
      loop_cpu_start_ = -1;
    }
    if (tty_ && opt_.progress) std::cerr << "\n";
    log_ << "coordinator: " << message << "\n";
    // End every server now; keep what was written. A failed server is ended by signal; the
    // others are asked to shut down first.
    if (code == kExitServerFailed) {
      fluid_.kill_now();
      dem_.kill_now();
    }
    end_servers();
  }
  // Each part on its own: a run.h5 that cannot be closed (a full disk) must not cost the summary.
  // A run that got this far but cannot finish its output did not succeed: exit 5.
  auto output_failed = [&](const std::string& what) {
    log_ << "coordinator: " << what << "\n";
    if (code != kExitDone) return;
    status = "output_failed";
    message = what;
    code = kExitOutputFailed;
  };
  try {
    if (writer_) writer_->close();
  } catch (const std::exception& e) {
    output_failed(std::string("could not close run.h5: ") + e.what());
  }
  if (series_.is_open()) {
    series_.close();
    if (series_.fail()) output_failed((opt_.out_dir / "series.csv").string() + ": could not be closed");
  }
  try {
    // Also when the output failed as it began (RunWriter not built), if its directory is there.
    if (output_began_ && std::filesystem::is_directory(opt_.out_dir)) write_summary(status, message);
  } catch (const std::exception& e) {
    log_ << "coordinator: could not write summary.json: " << e.what() << "\n";
    if (code == kExitDone) code = kExitOutputFailed;
  }
  if (code == kExitDone) log_ << "coordinator: done, " << step_ << " steps in " << seconds_since(t_start_) << " s; output in "
                             << opt_.out_dir.string() << "\n";
  sigaction(SIGINT, &old_int, nullptr);
  sigaction(SIGTERM, &old_term, nullptr);
  return code;
}

}  // namespace

std::shared_ptr<const ResumePoint> read_checkpoint(const std::filesystem::path& run_dir, ResolvedScene& scene,
                                                   std::int64_t* checkpoint_every) {
  const auto path = checkpoint_path(run_dir);
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path.string() + ": no checkpoint (was the run started with --checkpoint-every?)");
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  auto point = std::make_shared<ResumePoint>();
  if (!point->checkpoint.ParseFromString(bytes) || point->checkpoint.format_version() != 1 ||
      !point->checkpoint.has_coordinator())
    throw InputError(path.string() + ": not a readable checkpoint (format 1)");
  const auto& co = point->checkpoint.coordinator();
  scene = parse_scene(co.scene_text(), co.scene_file().empty() ? path.string() : co.scene_file());
  if (co.step() < 0 || co.step() > scene.steps)
    throw InputError(path.string() + ": checkpoint step " + std::to_string(co.step()) + " is outside the run's " +
                     std::to_string(scene.steps) + " steps");
  if (checkpoint_every) *checkpoint_every = co.checkpoint_every();
  return point;
}

int run_scene(const ResolvedScene& scene, const RunOptions& options, std::ostream& log) {
  CouplingRun run(scene, options, log);
  return run.execute();
}

}  // namespace coord
