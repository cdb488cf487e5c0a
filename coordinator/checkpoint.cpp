#include "checkpoint.hpp"

#include <unistd.h>

#include <cstdint>
#include <fstream>
#include <iostream>
#include <iterator>

#include "atomic_file.hpp"
#include "output.hpp"

namespace coord {

namespace pb = lbmdem::pb;
namespace ck = lbmdem::checkpoint;

std::filesystem::path checkpoint_path(const std::filesystem::path& run_dir) { return run_dir / "checkpoint.pb"; }

namespace {

constexpr int kCheckpointFormat = 2;
constexpr unsigned char kChecksumTag = (15 << 3) | 1;  // field 15, wire type fixed64
constexpr std::size_t kChecksumBytes = 9;

std::uint64_t fnv1a64(const char* data, std::size_t n) {
  std::uint64_t h = 0xcbf29ce484222325ull;
  for (std::size_t i = 0; i < n; ++i) {
    h ^= static_cast<unsigned char>(data[i]);
    h *= 0x100000001b3ull;
  }
  return h;
}

// checkpoint.proto: the checksum field, appended after the serialised message without it.
void append_checksum(std::string& bytes) {
  const std::uint64_t h = fnv1a64(bytes.data(), bytes.size());
  bytes.push_back(static_cast<char>(kChecksumTag));
  for (int k = 0; k < 8; ++k) bytes.push_back(static_cast<char>((h >> (8 * k)) & 0xff));
}

bool checksum_matches(const std::string& bytes) {
  if (bytes.size() < kChecksumBytes) return false;
  const std::size_t n = bytes.size() - kChecksumBytes;
  if (static_cast<unsigned char>(bytes[n]) != kChecksumTag) return false;
  std::uint64_t stored = 0;
  for (int k = 0; k < 8; ++k) stored |= std::uint64_t(static_cast<unsigned char>(bytes[n + 1 + k])) << (8 * k);
  return stored == fnv1a64(bytes.data(), n);
}

// The checkpoint is this run's: its step within the run, a part for each server the scene has
// (the fluid's of the scene's lattice), and the scene the directory's run.h5 was written for.
void check_identity(const ck::Checkpoint& c, const ResolvedScene& scene, const std::filesystem::path& run_dir,
                    const std::string& path) {
  const auto& co = c.coordinator();
  if (co.step() < 0 || co.step() > scene.steps)
    throw InputError(path + ": checkpoint step " + std::to_string(co.step()) + " is outside the run's " +
                     std::to_string(scene.steps) + " steps");
  if (scene.has_fluid != !c.fluid().empty() || scene.has_particles != !c.dem().empty())
    throw InputError(path + ": the servers' parts do not match its scene (fluid " +
                     (c.fluid().empty() ? "missing" : "present") + ", particles " +
                     (c.dem().empty() ? "missing" : "present") + ")");
  if (scene.has_fluid && (co.nx() != scene.fluid.nx || co.ny() != scene.fluid.ny || co.nz() != scene.fluid.nz))
    throw InputError(path + ": its lattice " + std::to_string(co.nx()) + "x" + std::to_string(co.ny()) + "x" +
                     std::to_string(co.nz()) + " is not its scene's");
  const RunFileIdentity run = read_run_identity(run_dir);
  if (run.exists && run.readable && run.scene_text != co.scene_text())
    throw InputError(path + ": it belongs to another run: its scene is not the one " + (run_dir / "run.h5").string() +
                     " was written for (was it copied from another run directory?)");
}

}  // namespace

void check_checkpoint_size(const ResolvedScene& s, const RunOptions& options) {
  constexpr double kCheckpointLimit = 2.0 * 1024 * 1024 * 1024 - 64.0 * 1024 * 1024;  // protobuf's 2 GiB
  if (options.checkpoint_every > 0 && s.has_fluid && double(s.fluid.cells()) * 19 * 8 > kCheckpointLimit)
    throw InputError(s.file + ": a checkpoint of " + std::to_string(s.fluid.cells()) +
                     " cells would exceed 2 GiB; --checkpoint-every is limited to about 14 million cells");
}

void write_checkpoint(const ResolvedScene& s_, const RunOptions& opt_, const RunState& st, TimeLedger& ledger,
                      ServerSet& servers, std::ostream& log_) {
  const auto timer = ledger.output_section();
  const std::int64_t step_ = st.step;
  ck::Checkpoint c;
  c.set_format_version(kCheckpointFormat);
  auto* co = c.mutable_coordinator();
  co->set_step(step_);
  co->set_scene_file(s_.file);
  co->set_scene_text(s_.text);
  *co->mutable_states() = st.states;
  *co->mutable_loads() = st.loads;
  co->mutable_contact_pairs()->Assign(st.contact_pairs.begin(), st.contact_pairs.end());
  co->mutable_wall_contacts()->Assign(st.wall_contacts.begin(), st.wall_contacts.end());
  co->set_checkpoint_every(opt_.checkpoint_every);
  co->set_max_mach(st.max_mach);
  co->set_max_overlap(st.max_overlap);
  co->set_max_particle_speed(st.max_particle_speed);
  ledger.save(*co);
  co->set_coupled_requests(st.coupled_requests);
  if (s_.has_fluid) co->set_precision(s_.fluid.precision);
  if (s_.has_particles) co->set_dem_contact_model(s_.dem.contact_model());
  if (s_.has_fluid) {
    co->set_nx(s_.fluid.nx);
    co->set_ny(s_.fluid.ny);
    co->set_nz(s_.fluid.nz);
  }
  auto fetch = [&](Server& server, std::string* out) {
    pb::Envelope env;
    env.set_step(step_);
    env.mutable_checkpoint_request();
    pb::Envelope reply = server.request(env);
    if (!reply.has_server_state() || reply.server_state().step() != step_)
      throw lbmdem::PeerError(server.name, step_, "answered the checkpoint request without its state at this step");
    *out = std::move(*reply.mutable_server_state()->mutable_state());
  };
  if (s_.has_fluid) fetch(servers.fluid, c.mutable_fluid());
  if (s_.has_particles) fetch(servers.dem, c.mutable_dem());
  std::string bytes;
  if (!c.SerializeToString(&bytes)) throw OutputError("checkpoint at step " + std::to_string(step_) + " exceeds 2 GiB");
  append_checksum(bytes);
  write_atomically(checkpoint_path(opt_.out_dir), bytes, /*stall_hook=*/true);
  if (!isatty(2) || !opt_.progress)
    log_ << "coordinator: checkpoint at step " << step_ << " (" << bytes.size() / 1048576.0 << " MiB)\n";
}

void restore_checkpoint(const ck::Checkpoint& c, const ResolvedScene& s_, RunState& st, TimeLedger& ledger,
                        ServerSet& servers, std::ostream& log_) {
  const auto& co = c.coordinator();
  auto give = [&](Server& server, const std::string& state) {
    pb::Envelope env;
    env.set_step(co.step());
    env.mutable_restore()->set_state(state);
    const pb::Envelope reply = server.request(env);
    if (reply.step() != co.step())
      throw lbmdem::PeerError(server.name, co.step(), "restored to step " + std::to_string(reply.step()));
  };
  if (s_.has_fluid) give(servers.fluid, c.fluid());
  if (s_.has_particles) give(servers.dem, c.dem());
  st.step = co.step();
  st.states = co.states();
  st.loads = co.loads();
  st.contact_pairs.assign(co.contact_pairs().begin(), co.contact_pairs().end());
  st.wall_contacts.assign(co.wall_contacts().begin(), co.wall_contacts().end());
  st.max_mach = co.max_mach();
  st.max_overlap = co.max_overlap();
  st.max_particle_speed = co.max_particle_speed();
  st.coupled_requests = co.coupled_requests();
  ledger.restore(co);
  log_ << "coordinator: resumed at step " << st.step << " of " << s_.steps << "\n";
}

std::shared_ptr<const ResumePoint> read_checkpoint(const std::filesystem::path& run_dir, ResolvedScene& scene,
                                                   std::int64_t* checkpoint_every) {
  const auto path = checkpoint_path(run_dir);
  std::error_code ec;
  if (!std::filesystem::exists(path, ec))
    throw InputError(path.string() + ": no checkpoint (was the run started with --checkpoint-every?)");
  if (!std::filesystem::is_regular_file(path, ec)) throw InputError(path.string() + ": not a file");
  std::ifstream in(path, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (!in.eof() && in.fail()) throw InputError(path.string() + ": cannot be read");
  return parse_checkpoint(bytes, path.string(), run_dir, scene, checkpoint_every);
}

std::shared_ptr<const ResumePoint> parse_checkpoint(const std::string& bytes, const std::string& label,
                                                    const std::filesystem::path& run_dir, ResolvedScene& scene,
                                                    std::int64_t* checkpoint_every) {
  auto point = std::make_shared<ResumePoint>();
  ck::Checkpoint& c = point->checkpoint;
  if (!c.ParseFromString(bytes) || !c.has_coordinator()) throw InputError(label + ": not a readable checkpoint");
  if (c.format_version() != kCheckpointFormat)
    throw InputError(label + ": not a readable checkpoint (format " + std::to_string(c.format_version()) +
                     "; this version reads format " + std::to_string(kCheckpointFormat) +
                     (c.format_version() == 1 ? ", which carries a checksum: start the run again" : "") + ")");
  if (!checksum_matches(bytes))
    throw InputError(label + ": its checksum does not match its contents: the file is damaged or cut short");
  const auto& co = c.coordinator();
  scene = parse_scene(co.scene_text(), co.scene_file().empty() ? label : co.scene_file());
  check_identity(c, scene, run_dir, label);
  if (checkpoint_every) *checkpoint_every = co.checkpoint_every();
  return point;
}

void seal_checkpoint(std::string& bytes) { append_checksum(bytes); }

}  // namespace coord
