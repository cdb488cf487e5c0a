#include "checkpoint.hpp"

#include <unistd.h>

#include <fstream>
#include <iostream>
#include <iterator>

#include "atomic_file.hpp"
#include "output.hpp"

namespace coord {

namespace pb = lbmdem::pb;
namespace ck = lbmdem::checkpoint;

std::filesystem::path checkpoint_path(const std::filesystem::path& run_dir) { return run_dir / "checkpoint.pb"; }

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
  c.set_format_version(1);
  auto* co = c.mutable_coordinator();
  co->set_step(step_);
  co->set_scene_file(s_.file);
  co->set_scene_text(s_.text);
  *co->mutable_states() = st.states;
  *co->mutable_loads() = st.loads;
  co->mutable_contact_pairs()->Assign(st.contact_pairs.begin(), st.contact_pairs.end());
  co->set_checkpoint_every(opt_.checkpoint_every);
  co->set_max_mach(st.max_mach);
  co->set_max_overlap(st.max_overlap);
  co->set_max_particle_speed(st.max_particle_speed);
  ledger.save(*co);
  co->set_coupled_requests(st.coupled_requests);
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
  if (s_.has_fluid) fetch(servers.fluid, c.mutable_fluid());
  if (s_.has_particles) fetch(servers.dem, c.mutable_dem());
  std::string bytes;
  if (!c.SerializeToString(&bytes)) throw OutputError("checkpoint at step " + std::to_string(step_) + " exceeds 2 GiB");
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

}  // namespace coord
