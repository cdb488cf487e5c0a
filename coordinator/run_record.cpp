#include "run_record.hpp"

#include <fcntl.h>
#include <limits.h>
#include <sys/stat.h>
#include <sys/statvfs.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <iomanip>
#include <iostream>
#include <sstream>
#include <unordered_map>
#include <unordered_set>

namespace coord {

namespace pb = lbmdem::pb;

namespace {

std::string hms(double s) {
  if (!std::isfinite(s) || s < 0) return "--:--:--";
  const long t = long(s + 0.5);
  char buf[32];
  std::snprintf(buf, sizeof buf, "%02ld:%02ld:%02ld", t / 3600, (t / 60) % 60, t % 60);
  return buf;
}

}  // namespace

void check_output_dir(const std::filesystem::path& dir) {
  namespace fs = std::filesystem;
  std::error_code ec;
  fs::path probe = fs::absolute(dir, ec);
  if (ec) throw InputError("--out " + dir.string() + ": " + ec.message());
  if (probe.string().size() >= PATH_MAX)
    throw InputError("--out " + dir.string() + ": the path is " + std::to_string(probe.string().size()) +
                     " bytes long; the system allows " + std::to_string(PATH_MAX - 1));
  for (const auto& part : probe)
    if (part.string().size() > NAME_MAX)
      throw InputError("--out " + dir.string() + ": the name " + part.string().substr(0, 40) + "... is " +
                       std::to_string(part.string().size()) + " bytes long; the system allows " +
                       std::to_string(NAME_MAX));
  while (!fs::exists(probe, ec) && probe.has_parent_path() && probe != probe.parent_path()) probe = probe.parent_path();
  if (!fs::is_directory(probe, ec))
    throw InputError("--out " + dir.string() + ": " + probe.string() + " exists and is not a directory");
  if (::access(probe.c_str(), W_OK | X_OK) != 0)
    throw InputError("--out " + dir.string() + ": cannot write in " + probe.string() + ": " + std::strerror(errno));
  // What access() cannot tell (file systems such as /proc or /sys, read-only mounts): make and
  // remove a directory there.
  const fs::path trial = probe / (".lbmdem-probe-" + std::to_string(::getpid()));
  if (::mkdir(trial.c_str(), 0700) != 0)
    throw InputError("--out " + dir.string() + ": cannot create anything in " + probe.string() + ": " +
                     std::strerror(errno));
  ::rmdir(trial.c_str());
}

void check_output_space(const std::filesystem::path& dir, const ResolvedScene& scene) {
  namespace fs = std::filesystem;
  std::error_code ec;
  fs::path probe = fs::absolute(dir, ec);
  while (!fs::exists(probe, ec) && probe.has_parent_path() && probe != probe.parent_path()) probe = probe.parent_path();
  struct statvfs st {};
  if (::statvfs(probe.c_str(), &st) != 0) return;  // unknown: the writes will tell
  const double free_bytes = double(st.f_bavail) * double(st.f_frsize);
  const double need = output_bytes_estimate(scene);
  if (need > free_bytes) {
    std::ostringstream m;
    m << std::setprecision(3) << scene.file << ": output: the run would write about " << need / 1e9
      << " GB, more than the " << free_bytes / 1e9 << " GB free on the file system of --out " << dir.string()
      << "; write frames less often (output.field_interval, particle_interval) or choose another --out";
    throw InputError(m.str());
  }
}

std::vector<Agglomerate> run_agglomerates(const ResolvedScene& s_, const RunState& st) {
  std::vector<std::int64_t> ids(st.states.id().begin(), st.states.id().end());
  std::vector<double> pos(st.states.position().begin(), st.states.position().end());
  auto groups = find_agglomerates(ids, pos, st.contact_pairs, s_.size, s_.particle_periodic);
  for (auto& g : groups)  // back into the box
    for (int a = 0; a < 3; ++a)
      if (s_.particle_periodic[a]) g.centre[a] -= s_.size[a] * std::floor((g.centre[a] - s_.origin[a]) / s_.size[a]);
  return groups;
}

RunRecord::~RunRecord() {
  if (lock_fd_ >= 0) ::close(lock_fd_);
}

// DIR/run.lock, held while the run writes DIR (released by the kernel however the process
// ends): a second run on the same directory is refused before it writes anything.
void RunRecord::lock_directory() {
  namespace fs = std::filesystem;
  std::error_code ec;
  fs::create_directories(opt_.out_dir, ec);
  if (ec) throw OutputError(opt_.out_dir.string() + ": cannot create: " + ec.message());
  const fs::path lock = opt_.out_dir / "run.lock";
  lock_fd_ = ::open(lock.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (lock_fd_ < 0) throw OutputError(lock.string() + ": cannot create: " + std::strerror(errno));
  if (::flock(lock_fd_, LOCK_EX | LOCK_NB) != 0) {
    const int err = errno;
    ::close(lock_fd_);
    lock_fd_ = -1;
    if (err == EWOULDBLOCK)
      throw InputError("--out " + opt_.out_dir.string() + ": another run is writing there (it holds " + lock.string() +
                       "); give each run its own directory");
    throw OutputError(lock.string() + ": cannot lock: " + std::strerror(err));
  }
}

Centreline run_centreline(const ResolvedScene& s) {
  Centreline line;
  for (int a = 0; a < 3; ++a) line.point[a] = s.origin[a] + 0.5 * s.size[a];
  if (s.has_fluid)
    for (int a = 1; a < 3; ++a)
      if (std::abs(s.fluid.pressure_gradient[a]) > std::abs(s.fluid.pressure_gradient[line.axis])) line.axis = a;
  return line;
}

RunRecord::RunRecord(const ResolvedScene& scene, const RunOptions& options, std::ostream& log, const RunState& state,
                     TimeLedger& ledger, ServerSet& servers)
    : s_(scene),
      opt_(options),
      log_(log),
      st_(state),
      ledger_(ledger),
      servers_(servers),
      tty_(isatty(2)),
      centreline_(run_centreline(scene)) {}

void RunRecord::begin(std::int64_t resume_step) {
  RunAttributes attr;
  attr.dt = s_.dt;
  attr.dem_substeps = s_.dem_substeps;
  attr.origin = s_.origin;
  attr.scene_text = s_.text;
  attr.centreline_point = centreline_.point;
  attr.centreline_axis = centreline_.axis;
  if (s_.has_fluid) {
    attr.dx = s_.fluid.dx;
    attr.rho0 = s_.fluid.rho0;
    attr.nx = s_.fluid.nx;
    attr.ny = s_.fluid.ny;
    attr.nz = s_.fluid.nz;
  }
  lock_directory();
  began_ = true;
  if (resume_step >= 0) {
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
  open_csv("series.csv",
           "step,time,mean_ux,mean_uy,mean_uz,max_fluid_speed,particles,mean_x,mean_y,mean_z,mean_vx,mean_vy,mean_vz,"
           "kinetic_energy,max_overlap_ratio,agglomerates,largest_agglomerate,wall_seconds,mlups\n",
           resume_step, series_);
  if (s_.has_particles)
    open_csv("agglomerates.csv",
             "step,time,agglomerate,size,centre_x,centre_y,centre_z,box_x,box_y,box_z,box_distance,far_id,far_distance,"
             "near_id,near_distance,wall_members\n",
             resume_step, agglomerates_);
}

void RunRecord::write_fields(std::int64_t step) {
  const auto timer = ledger_.output_section();
  pb::Envelope env;
  env.set_step(step);
  env.mutable_snapshot_request()->set_fields(true);
  const pb::Envelope reply = servers_.fluid.request(env);
  const auto& snap = reply.snapshot();
  const auto& f = s_.fluid;
  const std::size_t cells = std::size_t(f.cells());
  if (snap.step() != step || snap.density_size() != std::int64_t(cells) ||
      snap.velocity_size() != std::int64_t(3 * cells))
    throw lbmdem::PeerError(servers_.fluid.name, step, "snapshot of the wrong step or size");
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
}

void RunRecord::write_particles(std::int64_t step) {
  const auto timer = ledger_.output_section();
  ParticleFrame frame;
  frame.step = step;
  frame.time = step * s_.dt;
  const int n = st_.states.id_size();
  frame.id.assign(st_.states.id().begin(), st_.states.id().end());
  frame.radius.assign(st_.states.radius().begin(), st_.states.radius().end());
  frame.position.assign(st_.states.position().begin(), st_.states.position().end());
  frame.velocity.assign(st_.states.velocity().begin(), st_.states.velocity().end());
  frame.angular_velocity.assign(st_.states.angular_velocity().begin(), st_.states.angular_velocity().end());
  frame.angular_velocity.resize(3 * std::size_t(n), 0.0);
  frame.velocity.resize(3 * std::size_t(n), 0.0);
  frame.contact_force.assign(st_.states.contact_force().begin(), st_.states.contact_force().end());
  frame.contact_force.resize(3 * std::size_t(n), 0.0);
  frame.hydro_force.assign(st_.loads.force().begin(), st_.loads.force().end());
  frame.hydro_force.resize(3 * std::size_t(n), 0.0);
  frame.hydro_torque.assign(st_.loads.torque().begin(), st_.loads.torque().end());
  frame.hydro_torque.resize(3 * std::size_t(n), 0.0);
  // The agglomerates and wall contacts of the frame's step (the DEM reports them at every
  // output and report step).
  frame.agglomerate.assign(std::size_t(n), 0);
  frame.wall_contact.assign(std::size_t(n), 0);
  {
    std::unordered_map<std::int64_t, std::size_t> index;
    for (int i = 0; i < n; ++i) index[frame.id[std::size_t(i)]] = std::size_t(i);
    const auto groups = run_agglomerates(s_, st_);
    for (std::size_t k = 0; k < groups.size(); ++k)
      for (std::int64_t id : groups[k].ids) frame.agglomerate[index.at(id)] = std::int64_t(k);
    for (std::int64_t id : st_.wall_contacts)
      if (const auto it = index.find(id); it != index.end()) frame.wall_contact[it->second] = 1;
    frame.contact_pairs = st_.contact_pairs;
  }
  for (const std::vector<double>* v : {&frame.radius, &frame.position, &frame.velocity, &frame.angular_velocity,
                                       &frame.contact_force, &frame.hydro_force, &frame.hydro_torque})
    for (double x : *v)
      if (!std::isfinite(x))
        throw Unstable("non-finite particle state or load in the particle frame of step " + std::to_string(step));
  writer_->write_particles(frame);
}

void RunRecord::report(std::int64_t step) {
  const double wall = ledger_.wall_seconds();
  const double mlups = s_.has_fluid && wall > 0 ? double(s_.fluid.cells()) * step / wall / 1e6 : 0;
  const double u_scale = s_.has_fluid ? s_.fluid.dx / s_.fluid.dt : 0;
  double ux = 0, uy = 0, uz = 0;
  if (st_.have_fluid_health && st_.fluid_health.mean_velocity_size() == 3) {
    ux = st_.fluid_health.mean_velocity(0) * u_scale;
    uy = st_.fluid_health.mean_velocity(1) * u_scale;
    uz = st_.fluid_health.mean_velocity(2) * u_scale;
  }
  const int n = st_.states.id_size();
  std::int64_t agglomerate_count = 0, largest = n > 0 ? 1 : 0;
  std::vector<Agglomerate> groups;
  if (s_.has_particles) {
    groups = run_agglomerates(s_, st_);
    for (const auto& g : groups) agglomerate_count += g.ids.size() > 1;
    if (!groups.empty()) largest = std::int64_t(groups.front().ids.size());
  }
  double pvx = 0, pvy = 0, pvz = 0, px = 0, py = 0, pz = 0;
  for (int i = 0; i < n; ++i) {
    pvx += st_.states.velocity(3 * i) / n;
    pvy += st_.states.velocity(3 * i + 1) / n;
    pvz += st_.states.velocity(3 * i + 2) / n;
    px += st_.states.position(3 * i) / n;
    py += st_.states.position(3 * i + 1) / n;
    pz += st_.states.position(3 * i + 2) / n;
  }
  const double max_speed = st_.have_fluid_health ? st_.fluid_health.max_speed() * u_scale : 0.0;
  // Nothing non-finite is written: such a figure means the run has gone unstable (exit 4).
  const std::pair<const char*, double> figures[] = {{"mean_ux", ux},
                                                    {"mean_uy", uy},
                                                    {"mean_uz", uz},
                                                    {"max_fluid_speed", max_speed},
                                                    {"mean_x", px},
                                                    {"mean_y", py},
                                                    {"mean_z", pz},
                                                    {"mean_vx", pvx},
                                                    {"mean_vy", pvy},
                                                    {"mean_vz", pvz},
                                                    {"kinetic_energy", st_.dem_health.kinetic_energy()},
                                                    {"max_overlap_ratio", st_.dem_health.max_overlap_ratio()}};
  for (const auto& [name, value] : figures)
    if (!std::isfinite(value))
      throw Unstable("the run became unstable by step " + std::to_string(step) + ": its " + name +
                     " is not finite (series.csv keeps the rows before it)");
  series_ << step << ',' << step * s_.dt << ',' << ux << ',' << uy << ',' << uz << ',' << max_speed << ',' << n << ','
          << px << ',' << py << ',' << pz << ',' << pvx << ',' << pvy << ',' << pvz << ','
          << st_.dem_health.kinetic_energy() << ',' << st_.dem_health.max_overlap_ratio() << ',' << agglomerate_count
          << ',' << largest << ',' << wall << ',' << mlups << '\n';
  series_.flush();
  if (!series_) throw OutputError((opt_.out_dir / "series.csv").string() + ": write failed");
  if (s_.has_particles) write_agglomerate_rows(step, groups);  // positions finite: checked above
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

// agglomerates.csv: a row per agglomerate (singles too) of the report step.
void RunRecord::write_agglomerate_rows(std::int64_t step, const std::vector<Agglomerate>& groups) {
  std::unordered_map<std::int64_t, double> radius;
  for (int i = 0; i < st_.states.id_size(); ++i) radius[st_.states.id(i)] = st_.states.radius(i);
  std::unordered_set<std::int64_t> wall(st_.wall_contacts.begin(), st_.wall_contacts.end());
  for (std::size_t k = 0; k < groups.size(); ++k) {
    const Agglomerate& g = groups[k];
    const AgglomerateReading a = read_agglomerate(
        g, [&](std::int64_t id) { return radius.at(id); }, [&](std::int64_t id) { return wall.count(id) > 0; },
        centreline_, s_.origin, s_.size, s_.particle_periodic);
    agglomerates_ << step << ',' << step * s_.dt << ',' << k << ',' << g.ids.size();
    for (double c : g.centre) agglomerates_ << ',' << c;
    for (double c : a.box_centre) agglomerates_ << ',' << c;
    agglomerates_ << ',' << a.box_distance << ',' << a.far_id << ',' << a.far_distance << ',' << a.near_id << ','
                  << a.near_distance << ',' << a.wall_members << '\n';
  }
  agglomerates_.flush();
  if (!agglomerates_) throw OutputError((opt_.out_dir / "agglomerates.csv").string() + ": write failed");
}

void RunRecord::end_progress_line() {
  if (tty_ && opt_.progress) std::cerr << "\n";
}

std::vector<std::string> RunRecord::close() {
  std::vector<std::string> failed;
  try {
    if (writer_) writer_->close();
  } catch (const std::exception& e) {
    failed.push_back(std::string("could not close run.h5: ") + e.what());
  }
  for (auto& [file, name] : {std::pair{&series_, "series.csv"}, std::pair{&agglomerates_, "agglomerates.csv"}}) {
    if (!file->is_open()) continue;
    file->close();
    if (file->fail()) failed.push_back((opt_.out_dir / name).string() + ": could not be closed");
  }
  return failed;
}

// A CSV file of rows by step (series.csv, agglomerates.csv): new, or on resume the rows up to the
// checkpoint's step kept and the later ones (which the resumed run writes again) dropped.
void RunRecord::open_csv(const char* name, const char* header, std::int64_t keep_through_step, std::ofstream& out) {
  const auto path = opt_.out_dir / name;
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
  out.open(path, std::ios::trunc);
  if (!out) throw OutputError(path.string() + ": cannot write");
  out << kept;
  out << std::setprecision(10);
}

}  // namespace coord
