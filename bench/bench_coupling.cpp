// Coupled-run benchmark (issue 5 targets 3-6, issue 6 part 1's check cost): whole runs of the
// coordinator with both servers, timed by the run's own summary.json (wall time of the loop and
// the compute time each server reports), for
//   - the paper's duct case 9 (Table 5: 200 x 60 x 60 cells of 1 um, 5 um particles at 1 % solid
//     fraction, JKR 3 mJ/m^2) against the same duct without particles: coupled cell-update rate
//     as a fraction of the particle-free one, and the coupling overhead (wall time outside both
//     servers' compute: messaging, codecs, coordinator) over inproc, ipc and tcp, beside the
//     CPU time of the coupling's threads (the coordinator's loop and the ZeroMQ I/O threads of
//     all three processes, and on the direct path the fluid server's codec time for the DEM's
//     messages) as a share of the machine's CPUs over the run (cores x wall time): on this
//     2-core machine that time is taken from the fluid's sweep; the direct path (the default)
//     over each transport, and the hub over ipc;
//   - parallel efficiency 1 -> 2 fluid threads of the particle-free and the coupled step;
//   - "skip what a scene does not need" (DESIGN.md section 8): each item with and without;
//   - the instability checks at the default interval against checking every step.
// Usage: bench_coupling [--quick] [--json FILE]
//        bench_coupling --print-scene case9|free STEPS   (the duct scene, 2 fluid threads, to stdout)
#include <google/protobuf/util/json_util.h>
#include <sched.h>

#include <chrono>
#include <cstdlib>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <algorithm>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "launch.hpp"
#include "run.hpp"
#include "scene.hpp"
#include "summary.pb.h"

namespace {

namespace fs = std::filesystem;

struct Result {
  lbmdem::summary::Summary summary;
  double wall = 0;
};

Result run(const std::string& text, coord::Transport transport, const std::string& tag,
           coord::CouplingPath path = coord::CouplingPath::kAuto) {
  const coord::ResolvedScene scene = coord::parse_scene(text, tag);
  coord::RunOptions opt;
  opt.transport = transport;
  opt.coupling = path;
  opt.out_dir = fs::temp_directory_path() / ("lbmdem_bench_coupling_" + std::to_string(getpid()) + "_" + tag);
  opt.progress = false;
  opt.server_dir = LBMDEM_BINARY_DIR;
  std::ostringstream log;
  const int code = coord::run_scene(scene, opt, log);
  if (code != 0) {
    std::fprintf(stderr, "bench_coupling: run %s failed (exit %d):\n%s\n", tag.c_str(), code, log.str().c_str());
    std::exit(1);
  }
  std::ifstream in(opt.out_dir / "summary.json");
  std::stringstream ss;
  ss << in.rdbuf();
  Result r;
  (void)google::protobuf::util::JsonStringToMessage(ss.str(), &r.summary);
  r.wall = r.summary.wall_seconds();
  fs::remove_all(opt.out_dir);
  return r;
}

// The paper's duct (Table 5): 200 x 60 x 60 um, walls in y and z, periodic in x, water,
// dx = 1 um, tau 0.65 (dt = 5e-8 s), 5 MPa/m; `phi` solid fraction of 5 um particles placed at
// random (fixed seed) without overlap, away from the walls.
std::string duct_scene(double phi, int steps, int threads, const std::string& extra_particles = "", double gamma = 3e-3,
                       const std::string& model = "JKR", const std::string& output = "", bool single = false) {
  const double lx = 200e-6, ly = 60e-6, lz = 60e-6, r = 2.5e-6;
  std::ostringstream s;
  s << "name: \"duct case 9\"\n"
    << "domain { size { x: " << lx << " y: " << ly << " z: " << lz << " } periodic_x: true }\n"
    << "fluid { density: 1000 kinematic_viscosity: 1e-6 dx: 1e-6 tau: 0.65 pressure_gradient { x: 5e6 } threads: "
    << threads << (single ? " precision: FLOAT" : "") << " }\n"
    << "time { steps: " << steps << " }\n"
    << (output.empty() ? "output { field_interval: 1000000 particle_interval: 1000000 report_interval: 1000000 "
                         "write_initial: false }\n"
                       : output);
  const int n = int(std::lround(phi * lx * ly * lz / (4.0 / 3.0 * M_PI * r * r * r)));
  if (n > 0) {
    s << "particles {\n  contact_model: " << model << " restitution: 0.6 friction: 0.3\n";
    if (model == "LINEAR")
      s << "  normal_stiffness: 200\n";
    else
      s << "  youngs_modulus: 0.99e9 poisson_ratio: 0.31 surface_energy: " << gamma
        << " critical_rolling_angle: 0.01\n";
    s << extra_particles;
    std::mt19937_64 rng(9);
    std::uniform_real_distribution<double> ux(0, lx), uy(r + 1e-7, ly - r - 1e-7), uz(r + 1e-7, lz - r - 1e-7);
    std::vector<std::array<double, 3>> placed;
    while (int(placed.size()) < n) {
      const std::array<double, 3> p{ux(rng), uy(rng), uz(rng)};
      bool free = true;
      for (const auto& q : placed) {
        double dx = std::abs(p[0] - q[0]);
        dx = std::min(dx, lx - dx);
        if (dx * dx + (p[1] - q[1]) * (p[1] - q[1]) + (p[2] - q[2]) * (p[2] - q[2]) < 4.4 * r * r) free = false;
      }
      if (!free) continue;
      placed.push_back(p);
      s << "  particle { radius: " << r << " density: 1400 position { x: " << p[0] << " y: " << p[1] << " z: " << p[2]
        << " } }\n";
    }
    s << "}\n";
  }
  return s.str();
}

struct Row {
  std::string name, precision = "double";
  int threads = 2;
  double mlups = 0, roofline_fraction = -1, bytes_per_cell = -1, overhead_fraction = -1, seconds_per_step = 0;
  // coordinator + messaging CPU (+ the fluid's codec time for the DEM on the direct path) / (cores x wall)
  double coupling_cpu_fraction = 0;
  std::string note;
};

// CPUs this process may run on (the servers it starts inherit the mask).
int cores() {
  cpu_set_t set;
  CPU_ZERO(&set);
  if (sched_getaffinity(0, sizeof(set), &set) != 0) return 1;
  return std::max(1, CPU_COUNT(&set));
}

std::vector<Row> rows;

void print(const Row& r) {
  std::printf("%-46s %7d %9.2f %11.3f %10.1f%% %10.1f%%  %s\n", r.name.c_str(), r.threads, r.mlups,
              r.seconds_per_step * 1e3, 100 * r.overhead_fraction, 100 * r.coupling_cpu_fraction, r.note.c_str());
  std::fflush(stdout);
}

// Records a row (and prints it).
void add(const std::string& name, const Result& r, int threads, std::int64_t cells, std::int64_t steps,
         const std::string& note = "", const std::string& precision = "double") {
  Row row;
  row.name = name;
  row.threads = threads;
  row.note = note;
  row.precision = precision;
  row.mlups = r.wall > 0 ? double(cells) * steps / r.wall * 1e-6 : 0;
  row.seconds_per_step = r.wall / double(steps);
  const auto& s = r.summary;
  row.overhead_fraction = r.wall > 0 ? s.coupling_seconds() / r.wall : 0;
  row.coupling_cpu_fraction =
      r.wall > 0
          ? (s.coordinator_cpu_seconds() + s.messaging_cpu_seconds() + s.link_codec_seconds()) / (cores() * r.wall)
          : 0;
  rows.push_back(row);
  print(rows.back());
}

// "x.xxx ms/step" of `seconds` over `steps`.
std::string ms_per_step(double seconds, int steps) { return std::to_string(seconds / steps * 1e3) + " ms/step"; }

}  // namespace

int main(int argc, char** argv) {
  coord::prepare_coordinator_process(argv);  // as coordinator's main (launch.hpp)
  bool quick = false;
  std::string json;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--quick") == 0)
      quick = true;
    else if (std::strcmp(argv[i], "--json") == 0 && i + 1 < argc)
      json = argv[++i];
    else if (std::strcmp(argv[i], "--print-scene") == 0 && i + 2 < argc) {
      // The duct scene of the case-9 rows (or, with "free", without particles) to run by hand:
      // bench_coupling --print-scene case9|free STEPS > scene.pbtxt
      const bool free = std::strcmp(argv[i + 1], "free") == 0;
      std::fputs(duct_scene(free ? 0.0 : 0.01, std::atoi(argv[i + 2]), 2).c_str(), stdout);
      return 0;
    } else {
      std::fprintf(stderr, "usage: %s [--quick] [--json FILE] | --print-scene case9|free STEPS\n", argv[0]);
      return 2;
    }
  }
  const int steps = quick ? 30 : 200;
  const std::int64_t cells = 200LL * 60 * 60;
  std::printf("Coupled runs (coordinator + both servers; wall time of the run loop from summary.json)\n");
  std::printf("%-46s %7s %9s %11s %11s %11s  %s\n", "case", "threads", "MLUPS", "ms/step", "overhead", "coupl. CPU",
              "");

  // 3-5. Duct case 9 against the particle-free duct, by transport and thread count.
  const Result free1 = run(duct_scene(0, steps, 1), coord::Transport::kIpc, "free1");
  add("duct 200x60x60, no particles, ipc", free1, 1, cells, steps);
  const Result free2 = run(duct_scene(0, steps, 2), coord::Transport::kIpc, "free2");
  add("duct 200x60x60, no particles, ipc", free2, 2, cells, steps,
      "efficiency 1->2 threads " + std::to_string(int(std::lround(100 * free1.wall / (2 * free2.wall)))) + " %");
  // The default (direct) path over each transport, and the hub over ipc beside it.
  Result coupled[4];
  const char* tname[4] = {"inproc", "ipc", "tcp", "ipc, hub"};
  const coord::Transport tr[4] = {coord::Transport::kInproc, coord::Transport::kIpc, coord::Transport::kTcp,
                                  coord::Transport::kIpc};
  for (int t = 0; t < 4; ++t) {
    coupled[t] = run(duct_scene(0.01, steps, 2), tr[t], std::string("case9_") + std::to_string(t),
                     t == 3 ? coord::CouplingPath::kHub : coord::CouplingPath::kAuto);
    const auto& s = coupled[t].summary;
    add(std::string("duct case 9, 1 % particles, ") + tname[t], coupled[t], 2, cells, steps,
        std::to_string(int(std::lround(100 * free2.wall / coupled[t].wall))) + " % of the particle-free rate; " +
            s.coupling() + ", " + std::to_string(s.coupled_requests()) + " requests; fluid " +
            std::to_string(int(std::lround(100 * s.fluid_seconds() / coupled[t].wall))) + " %, DEM " +
            std::to_string(int(std::lround(100 * s.dem_seconds() / coupled[t].wall))) + " % (" +
            std::to_string(int(std::lround(100 * s.dem_overlapped_seconds() / std::max(1e-12, s.dem_seconds())))) +
            " % of it during the fluid's sweep)");
  }
  {  // float populations (the covered cells' collision is in double either way)
    const Result free_f = run(duct_scene(0, steps, 2, "", 3e-3, "JKR", "", true), coord::Transport::kIpc, "free_f");
    add("duct 200x60x60, no particles, ipc", free_f, 2, cells, steps, "float", "float");
    const Result case_f = run(duct_scene(0.01, steps, 2, "", 3e-3, "JKR", "", true), coord::Transport::kIpc, "case9_f");
    add("duct case 9, 1 % particles, ipc", case_f, 2, cells, steps,
        "float: " + std::to_string(int(std::lround(100 * free_f.wall / case_f.wall))) +
            " % of the particle-free float rate",
        "float");
  }
  const Result coupled1 = run(duct_scene(0.01, steps, 1), coord::Transport::kIpc, "case9_1");
  add("duct case 9, 1 % particles, ipc", coupled1, 1, cells, steps,
      "coupled step efficiency 1->2 threads " +
          std::to_string(int(std::lround(100 * coupled1.wall / (2 * coupled[1].wall)))) + " %");

  // 6. Skip what a scene does not need: each with and without.
  std::printf("\nSkipped work (with / without the feature; small runs, 2 threads, ipc)\n");
  const int s_steps = quick ? 20 : 100;
  {  // no IMB work without particles, and plain BGK on the cells no particle covers
    const Result a = run(duct_scene(0.01, s_steps, 2), coord::Transport::kIpc, "skip_imb_a");
    const Result b = run(duct_scene(0, s_steps, 2), coord::Transport::kIpc, "skip_imb_b");
    add("skip: IMB, 110 particles (IMB on covered cells)", a, 2, cells, s_steps,
        "fluid " + ms_per_step(a.summary.fluid_seconds(), s_steps));
    add("skip: IMB, no particles (no IMB, no DEM server)", b, 2, cells, s_steps,
        "fluid " + ms_per_step(b.summary.fluid_seconds(), s_steps));
  }
  {  // no adhesion work when gamma = 0; no rolling/twisting work in a model without them
    for (const auto& [label, model, gamma] :
         {std::tuple<const char*, const char*, double>{"skip: adhesion, JKR gamma 3 mJ/m^2", "JKR", 3e-3},
          {"skip: adhesion, JKR gamma 0 (Hertz branch)", "JKR", 0.0},
          {"skip: rotation resistance, LINEAR (none)", "LINEAR", 0.0}}) {
      const Result r = run(duct_scene(0.05, s_steps, 2, "", gamma, model), coord::Transport::kIpc, "skip_dem");
      add(label, r, 2, cells, s_steps, "DEM " + ms_per_step(r.summary.dem_seconds(), s_steps) + " (5 % solids)");
    }
  }
  {  // no work on solid cells: the same fluid cells, padded with solid obstacle cells
    const std::string base = duct_scene(0, s_steps, 2);
    std::string padded = base;
    padded.replace(padded.find("y: 6e-05 z: 6e-05"), 17, "y: 0.00012 z: 6e-05");
    padded.replace(
        padded.find("periodic_x: true }"), 18,
        "periodic_x: true obstacles { box { lo { x: 0 y: 6e-05 z: 0 } hi { x: 0.0002 y: 0.00012 z: 6e-05 } } } }");
    const Result a = run(base, coord::Transport::kIpc, "skip_solid_a");
    const Result b = run(padded, coord::Transport::kIpc, "skip_solid_b");
    add("skip: solid cells, 720k fluid cells", a, 2, cells, s_steps);
    add("skip: solid cells, same + 720k solid cells", b, 2, cells, s_steps,
        "rate per fluid cell; " + std::to_string(int(std::lround(100 * a.wall / b.wall))) + " % of the unpadded");
  }
  {  // no output work between intervals
    const std::string every = "output { field_interval: 10 particle_interval: 10 report_interval: 10 }\n";
    const Result a = run(duct_scene(0.01, s_steps, 2, "", 3e-3, "JKR", every), coord::Transport::kIpc, "skip_out_a");
    const Result b = run(duct_scene(0.01, s_steps, 2), coord::Transport::kIpc, "skip_out_b");
    add("skip: output, fields every 10 steps", a, 2, cells, s_steps,
        "output " + ms_per_step(a.summary.output_seconds(), s_steps));
    add("skip: output, no frame in the run", b, 2, cells, s_steps,
        "output " + ms_per_step(b.summary.output_seconds(), s_steps));
  }
  {  // no per-step exchange without particles: the fluid advances to the next event in one
     // message. A tiny lattice (8^3 cells) so that the message round trip itself shows.
    const int n = quick ? 1000 : 5000;
    auto tiny = [&](int report) {
      return "domain { size { x: 8e-6 y: 8e-6 z: 8e-6 } periodic_x: true }\n"
             "fluid { density: 1000 kinematic_viscosity: 1e-6 dx: 1e-6 tau: 0.8 pressure_gradient { x: 1e3 } threads: "
             "1 }\n"
             "time { steps: " +
             std::to_string(n) +
             " }\n"
             "output { field_interval: 1000000 report_interval: " +
             std::to_string(report) +
             " write_initial: false }\n"
             "stability { check_interval: 1000000 }\n";
    };
    for (int t = 0; t < 3; ++t) {
      const Result a = run(tiny(1), tr[t], std::string("msg_") + tname[t]);
      add(std::string("skip: messages, 8^3 cells, one per step, ") + tname[t], a, 1, 512, n,
          "round trip " + std::to_string((a.wall - a.summary.fluid_seconds()) / n * 1e6) + " us");
    }
    const Result b = run(tiny(1000000), coord::Transport::kIpc, "msg_one");
    add("skip: messages, 8^3 cells, one for the run, ipc", b, 1, 512, n);
  }
  {                                        // instability checks (issue 6 part 1): every step against only the last step
    constexpr int kDefaultInterval = 200;  // scene.proto, Stability.check_interval
    const Result a =
        run(duct_scene(0.01, s_steps, 2) + "stability { check_interval: 1 }\n", coord::Transport::kIpc, "check_a");
    const Result b = run(duct_scene(0.01, s_steps, 2) + "stability { check_interval: 1000000 }\n",
                         coord::Transport::kIpc, "check_b");
    add("checks: every step", a, 2, cells, s_steps, "fluid " + ms_per_step(a.summary.fluid_seconds(), s_steps));
    const double per_check = (a.summary.fluid_seconds() - b.summary.fluid_seconds()) / (s_steps - 1);
    const double step = b.summary.fluid_seconds() / s_steps;
    add("checks: only at the last step", b, 2, cells, s_steps,
        "a check costs " + std::to_string(per_check * 1e3) + " ms = " + std::to_string(per_check / step) +
            " steps: " + std::to_string(100 * per_check / kDefaultInterval / step) +
            " % of the run at the default interval (" + std::to_string(kDefaultInterval) + ")");
  }
  if (!json.empty()) {
    std::ofstream out(json);
    out << "[\n";
    for (std::size_t i = 0; i < rows.size(); ++i) {
      const Row& r = rows[i];
      out << "  {\"name\": \"" << r.name << "\", \"precision\": \"" << r.precision << "\", \"threads\": " << r.threads
          << ", \"mlups\": " << r.mlups << ", \"roofline_fraction\": null, \"bytes_per_cell\": null"
          << ", \"overhead_fraction\": " << r.overhead_fraction
          << ", \"coupling_cpu_fraction\": " << r.coupling_cpu_fraction
          << ", \"seconds_per_step\": " << r.seconds_per_step << ", \"note\": \"" << r.note << "\"}"
          << (i + 1 < rows.size() ? "," : "") << "\n";
    }
    out << "]\n";
  }
  return 0;
}
