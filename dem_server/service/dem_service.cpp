#include "dem_service.hpp"

#include <chrono>
#include <cmath>
#include <stdexcept>
#include <unordered_set>

#include "checkpoint.pb.h"

namespace dem_service {

namespace pb = lbmdem::pb;

namespace {

dem::Vec3 vec3(const google::protobuf::RepeatedField<double>& v, const char* name) {
  if (v.empty()) return dem::Vec3::Zero();
  if (v.size() != 3) throw std::invalid_argument(std::string(name) + " must have 3 components");
  return {v[0], v[1], v[2]};
}

dem::Vec3 row(const google::protobuf::RepeatedField<double>& v, int i) {
  return {v[3 * i], v[3 * i + 1], v[3 * i + 2]};
}

void check_rows(const google::protobuf::RepeatedField<double>& v, int n, const char* name) {
  if (v.size() != 3 * n && !(v.empty()))
    throw std::invalid_argument(std::string(name) + " holds " + std::to_string(v.size()) + " numbers for " +
                                std::to_string(n) + " particles (need 3 each)");
}

void put(google::protobuf::RepeatedField<double>* out, const std::vector<dem::Vec3>& v) {
  out->Resize(static_cast<int>(3 * v.size()), 0.0);
  double* p = out->mutable_data();
  for (std::size_t i = 0; i < v.size(); ++i)
    for (int k = 0; k < 3; ++k) p[3 * i + k] = v[i][k];
}

// A protocol surface as the DEM's: vertex and index arrays checked for length and range (the
// DemSystem checks the triangles themselves).
geom::Surface surface(const pb::Surface& in, int k) {
  const std::string where = "surfaces[" + std::to_string(k) + "] ('" + in.name() + "')";
  if (in.vertices_size() % 3 != 0 || in.triangles_size() % 3 != 0)
    throw std::invalid_argument(where + ": vertex and triangle arrays must hold 3 numbers per entry");
  geom::Surface s;
  s.name = in.name();
  const int nv = in.vertices_size() / 3;
  s.vertices.reserve(nv);
  for (int v = 0; v < nv; ++v) s.vertices.push_back(row(in.vertices(), v));
  for (int t = 0; t < in.triangles_size(); t += 3) {
    geom::Triangle tri{in.triangles(t), in.triangles(t + 1), in.triangles(t + 2)};
    for (const std::uint32_t v : tri)
      if (v >= static_cast<std::uint32_t>(nv))
        throw std::invalid_argument(where + ": triangle " + std::to_string(t / 3) + " names vertex " +
                                    std::to_string(v) + " of " + std::to_string(nv));
    s.triangles.push_back(tri);
  }
  s.adhesive = !in.non_adhesive();
  if (in.has_surface_energy()) s.surface_energy = in.surface_energy();
  return s;
}

}  // namespace

dem::ContactParams contact_params(const pb::DemSetup& s) {
  dem::ContactParams c;
  const auto* refl = s.GetReflection();
  for (const dem::ContactParamInfo& p : dem::kContactParams) {
    if (!p.member) continue;
    const auto* field = s.GetDescriptor()->FindFieldByName(std::string(p.name));
    if (!field) throw std::logic_error("coupling.proto DemSetup has no field " + std::string(p.name));
    c.*p.member = refl->GetDouble(s, field);
  }
  return c;
}

DemService::DemService(std::string contact_model) : contact_model_(std::move(contact_model)) {
  std::string names;
  for (const auto& m : dem::DemSystem::available_contact_models()) {
    if (m.name == contact_model_) {
      adhesive_ = m.adhesive;
      return;
    }
    names += (names.empty() ? "" : ", ") + m.name;
  }
  throw std::invalid_argument("unknown contact model '" + contact_model_ + "' (this build has: " + names + ")");
}

pb::Envelope DemService::handle(const pb::Envelope& request, lbmdem::ServeResult& result) {
  switch (request.body_case()) {
    case pb::Envelope::kHello: {
      pb::Envelope reply;
      auto* caps = reply.mutable_capabilities();
      caps->set_server_name(kServerName);
      caps->set_server_version(LBMDEM_VERSION);
      caps->set_role("dem");
      caps->add_contact_models(contact_model_);
      caps->set_adhesion(adhesive_);
      caps->set_walls(true);
      caps->set_surfaces(true);
      caps->set_periodic(true);
      caps->set_checkpoint(true);
      return reply;
    }
    case pb::Envelope::kSetup:
      if (!request.setup().has_dem()) throw std::invalid_argument("setup carries no DEM set-up");
      return on_setup(request.setup().dem());
    case pb::Envelope::kAdvance:
      return on_advance(request);
    case pb::Envelope::kSnapshotRequest: {
      if (!system_) throw std::logic_error("snapshot before setup");
      pb::Envelope reply;
      reply.set_step(step_);
      reply.mutable_snapshot()->set_step(step_);
      fill_states(reply.mutable_snapshot()->mutable_particles());
      return reply;
    }
    case pb::Envelope::kCheckpointRequest:
      return on_checkpoint();
    case pb::Envelope::kRestore:
      return on_restore(request.restore());
    case pb::Envelope::kShutdown: {
      result.stop = true;
      pb::Envelope reply;
      reply.mutable_ack();
      return reply;
    }
    default:
      throw std::invalid_argument("dem_server does not handle request body " +
                                  std::to_string(static_cast<int>(request.body_case())));
  }
}

namespace {

namespace ck = lbmdem::checkpoint;

void put_spring(ck::Spring* out, const dem::SpringState& s) {
  for (int k = 0; k < 3; ++k) out->add_tangential(s.tangential[k]);
  for (int k = 0; k < 3; ++k) out->add_rolling(s.rolling[k]);
  out->set_twist(s.twist);
  out->set_contact_radius_root(s.contact_radius_root);
  out->set_zero_load_radius(s.zero_load_radius);
}

dem::SpringState get_spring(const ck::Spring& in) {
  if (in.tangential_size() != 3 || in.rolling_size() != 3)
    throw std::invalid_argument("restore: a contact spring needs 3 tangential and 3 rolling components");
  dem::SpringState s;
  s.tangential = row(in.tangential(), 0);
  s.rolling = row(in.rolling(), 0);
  s.twist = in.twist();
  s.contact_radius_root = in.contact_radius_root();
  s.zero_load_radius = in.zero_load_radius();
  return s;
}

std::vector<dem::Vec3> rows(const google::protobuf::RepeatedField<double>& v, int n, const char* name) {
  if (v.size() != 3 * n)
    throw std::invalid_argument(std::string("restore: ") + name + " holds " + std::to_string(v.size()) +
                                " numbers for " + std::to_string(n) + " particles");
  std::vector<dem::Vec3> out(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) out[static_cast<std::size_t>(i)] = row(v, i);
  return out;
}

}  // namespace

pb::Envelope DemService::on_checkpoint() {
  if (!system_) throw std::logic_error("checkpoint before setup");
  const dem::DemState st = system_->state();
  const dem::Particles& p = st.particles;
  ck::DemState out;
  out.set_step(step_);
  out.set_substep_count(st.substep_count);
  out.set_contact_model(contact_model_);
  out.mutable_id()->Assign(p.id.begin(), p.id.end());
  out.mutable_radius()->Assign(p.radius.begin(), p.radius.end());
  out.mutable_mass()->Assign(p.mass.begin(), p.mass.end());
  out.mutable_inertia()->Assign(p.inertia.begin(), p.inertia.end());
  put(out.mutable_position(), p.position);
  put(out.mutable_velocity(), p.velocity);
  put(out.mutable_angular_velocity(), p.angular_velocity);
  put(out.mutable_external_force(), p.external_force);
  put(out.mutable_external_torque(), p.external_torque);
  put(out.mutable_contact_force(), p.contact_force);
  put(out.mutable_contact_torque(), p.contact_torque);
  for (dem::Motion m : p.motion) out.add_motion(static_cast<int>(m));
  for (const auto& c : st.pairs) {
    out.add_pair_owner(c.owner);
    out.add_pair_partner(c.partner);
    put_spring(out.add_pair_spring(), c.spring);
  }
  for (const auto& w : st.walls) {
    out.add_wall_particle(w.particle);
    out.add_wall_index(w.wall);
    put_spring(out.add_wall_spring(), w.spring);
  }
  for (const auto& c : st.surface_contacts) {
    out.add_surface_particle(c.particle);
    out.add_surface_index(c.surface);
    for (int k = 0; k < 3; ++k) out.add_surface_normal(c.normal[k]);
    put_spring(out.add_surface_spring(), c.spring);
  }
  pb::Envelope reply;
  reply.set_step(step_);
  reply.mutable_server_state()->set_step(step_);
  out.SerializeToString(reply.mutable_server_state()->mutable_state());
  return reply;
}

pb::Envelope DemService::on_restore(const pb::Restore& request) {
  if (!system_) throw std::logic_error("restore before setup");
  ck::DemState in;
  if (!in.ParseFromString(request.state())) throw std::invalid_argument("restore: not a dem_server state");
  if (in.contact_model() != contact_model_)
    throw std::invalid_argument("restore: the state is of contact model '" + in.contact_model() +
                                "', this dem_server runs '" + contact_model_ + "'");
  if (in.step() < 0 || in.substep_count() != in.step() * substeps_per_step_)
    throw std::invalid_argument("restore: clock at sub-step " + std::to_string(in.substep_count()) + " for step " +
                                std::to_string(in.step()) + " does not match " + std::to_string(substeps_per_step_) +
                                " sub-steps per step");
  const int n = in.id_size();
  if (in.radius_size() != n || in.mass_size() != n || in.inertia_size() != n || in.motion_size() != n)
    throw std::invalid_argument("restore: particle arrays of different lengths");
  dem::DemState st;
  dem::Particles& p = st.particles;
  p.id.assign(in.id().begin(), in.id().end());
  p.radius.assign(in.radius().begin(), in.radius().end());
  p.mass.assign(in.mass().begin(), in.mass().end());
  p.inertia.assign(in.inertia().begin(), in.inertia().end());
  p.position = rows(in.position(), n, "position");
  p.velocity = rows(in.velocity(), n, "velocity");
  p.angular_velocity = rows(in.angular_velocity(), n, "angular_velocity");
  p.external_force = rows(in.external_force(), n, "external_force");
  p.external_torque = rows(in.external_torque(), n, "external_torque");
  p.contact_force = rows(in.contact_force(), n, "contact_force");
  p.contact_torque = rows(in.contact_torque(), n, "contact_torque");
  for (int m : in.motion()) {
    if (m < 0 || m > 2) throw std::invalid_argument("restore: unknown particle motion " + std::to_string(m));
    p.motion.push_back(static_cast<dem::Motion>(m));
  }
  // The scene's particles (ids) must be the ones of the state: a checkpoint of another scene is refused.
  const dem::Particles& mine = system_->particles();
  if (std::unordered_set<std::int64_t>(mine.id.begin(), mine.id.end()) !=
      std::unordered_set<std::int64_t>(p.id.begin(), p.id.end()))
    throw std::invalid_argument("restore: the state's particle ids are not those of the scene");
  if (in.pair_partner_size() != in.pair_owner_size() || in.pair_spring_size() != in.pair_owner_size() ||
      in.wall_index_size() != in.wall_particle_size() || in.wall_spring_size() != in.wall_particle_size() ||
      in.surface_index_size() != in.surface_particle_size() || in.surface_spring_size() != in.surface_particle_size() ||
      in.surface_normal_size() != 3 * in.surface_particle_size())
    throw std::invalid_argument("restore: contact arrays of different lengths");
  for (int k = 0; k < in.pair_owner_size(); ++k)
    st.pairs.push_back({in.pair_owner(k), in.pair_partner(k), get_spring(in.pair_spring(k))});
  for (int k = 0; k < in.wall_particle_size(); ++k)
    st.walls.push_back({in.wall_particle(k), in.wall_index(k), get_spring(in.wall_spring(k))});
  for (int k = 0; k < in.surface_particle_size(); ++k)
    st.surface_contacts.push_back(
        {in.surface_particle(k), in.surface_index(k), row(in.surface_normal(), k), get_spring(in.surface_spring(k))});
  st.substep_count = in.substep_count();
  system_->restore(st);  // throws std::invalid_argument, changing nothing, on an inconsistent state
  step_ = in.step();
  pb::Envelope reply;
  reply.set_step(step_);
  reply.mutable_ack();
  return reply;
}

pb::Envelope DemService::on_setup(const pb::DemSetup& s) {
  if (s.contact_model() != contact_model_)
    throw std::invalid_argument("contact model '" + s.contact_model() + "' requested, this dem_server runs '" +
                                contact_model_ + "'");
  if (s.substeps_per_step() < 1) throw std::invalid_argument("substeps_per_step must be >= 1");
  dem::DemSetup setup;
  setup.domain_lo = vec3(s.domain_lo(), "domain_lo");
  setup.domain_hi = vec3(s.domain_hi(), "domain_hi");
  setup.periodic = {s.periodic_x(), s.periodic_y(), s.periodic_z()};
  setup.gravity = vec3(s.gravity(), "gravity");
  setup.fluid_density = s.fluid_density();
  setup.substep = s.substep();
  setup.contact = contact_params(s);  // DemSystem checks them (and surface energy against the model)
  setup.contact_model = contact_model_;
  for (const auto& w : s.walls()) {
    dem::PlaneWall wall;
    wall.point = vec3(w.point(), "wall point");
    wall.normal = vec3(w.normal(), "wall normal");
    wall.adhesive = !w.non_adhesive();
    if (w.has_surface_energy()) wall.surface_energy = w.surface_energy();
    setup.walls.push_back(wall);
  }
  for (int k = 0; k < s.surfaces_size(); ++k) setup.surfaces.push_back(surface(s.surfaces(k), k));
  auto system = std::make_unique<dem::DemSystem>(setup);
  const auto& p = s.particles();
  const int n = p.id_size();
  if (p.radius_size() != n || s.density_size() != n || (s.kind_size() != n && s.kind_size() != 0))
    throw std::invalid_argument("particle arrays of different lengths");
  check_rows(p.position(), n, "position");
  check_rows(p.velocity(), n, "velocity");
  check_rows(p.angular_velocity(), n, "angular_velocity");
  if (p.position().empty() && n > 0) throw std::invalid_argument("particle positions missing");
  for (int i = 0; i < n; ++i) {
    dem::ParticleInit init;
    init.id = p.id(i);
    init.radius = p.radius(i);
    init.density = s.density(i);
    init.position = row(p.position(), i);
    if (!p.velocity().empty()) init.velocity = row(p.velocity(), i);
    if (!p.angular_velocity().empty()) init.angular_velocity = row(p.angular_velocity(), i);
    const int kind = s.kind_size() ? s.kind(i) : 0;
    if (kind < 0 || kind > 2)
      throw std::invalid_argument("particle " + std::to_string(p.id(i)) + ": unknown kind " + std::to_string(kind));
    init.motion = static_cast<dem::Motion>(kind);  // 0 free, 1 fixed, 2 prescribed (same numbering)
    system->add_particle(init);
  }
  system_ = std::move(system);
  substeps_per_step_ = s.substeps_per_step();
  step_ = 0;
  pb::Envelope reply;
  reply.mutable_ack();
  return reply;
}

pb::Envelope DemService::on_advance(const pb::Envelope& request) {
  if (!system_) throw std::logic_error("advance before setup");
  const auto& adv = request.advance();
  if (adv.steps() < 1) throw std::invalid_argument("advance needs steps >= 1");
  if (adv.substeps() != substeps_per_step_)
    throw std::invalid_argument("advance asks for " + std::to_string(adv.substeps()) +
                                " sub-steps per step, set up with " + std::to_string(substeps_per_step_));
  if (step_ + adv.steps() != request.step())
    throw std::invalid_argument("advance to step " + std::to_string(request.step()) +
                                " does not match the DEM clock at step " + std::to_string(step_));
  const int n = static_cast<int>(system_->particles().size());
  const auto& loads = adv.loads();
  std::vector<dem::Vec3> force(n, dem::Vec3::Zero()), torque(n, dem::Vec3::Zero());
  if (loads.id_size() > 0) {
    if (loads.id_size() != n)
      throw std::invalid_argument("loads for " + std::to_string(loads.id_size()) + " particles, system has " +
                                  std::to_string(n));
    check_rows(loads.force(), n, "loads.force");
    check_rows(loads.torque(), n, "loads.torque");
    for (int i = 0; i < n; ++i) {
      if (loads.id(i) != system_->particles().id[i])
        throw std::invalid_argument("loads out of order: id " + std::to_string(loads.id(i)) + " at index " +
                                    std::to_string(i));
      if (!loads.force().empty()) force[i] = row(loads.force(), i);
      if (!loads.torque().empty()) torque[i] = row(loads.torque(), i);
    }
  }
  const auto t0 = std::chrono::steady_clock::now();
  system_->set_external_loads(force, torque);
  const std::int64_t before = system_->substep_count();
  system_->advance(adv.steps() * substeps_per_step_);
  step_ += adv.steps();
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  pb::Envelope reply;
  reply.set_step(step_);
  auto* out = reply.mutable_advanced();
  out->set_step(step_);
  out->set_substeps_done(system_->substep_count() - before);
  out->set_clock_substeps(system_->substep_count());
  fill_states(out->mutable_particles());
  auto* health = out->mutable_health();
  const auto& ps = system_->particles();
  double vmax = 0;
  std::int64_t bad = -1;
  for (int i = 0; i < n; ++i) {
    const bool finite = ps.position[i].allFinite() && ps.velocity[i].allFinite() && ps.angular_velocity[i].allFinite();
    if (!finite && bad < 0) bad = i;
    if (finite) vmax = std::max(vmax, ps.velocity[i].norm());
  }
  health->set_finite(bad < 0);
  health->set_first_bad_index(bad);
  health->set_max_speed(vmax);
  health->set_max_overlap_ratio(system_->max_overlap_ratio());
  health->set_kinetic_energy(system_->kinetic_energy());
  if (adv.contacts()) {
    for (const auto& [a, b] : system_->contact_pairs()) {
      out->add_contact_pairs(a);
      out->add_contact_pairs(b);
    }
    for (std::int64_t id : system_->wall_contact_ids()) out->add_wall_contacts(id);
  }
  out->set_compute_seconds(seconds);
  return reply;
}

void DemService::fill_states(pb::ParticleStates* out) const {
  const auto& ps = system_->particles();
  out->mutable_id()->Assign(ps.id.begin(), ps.id.end());
  out->mutable_radius()->Assign(ps.radius.begin(), ps.radius.end());
  put(out->mutable_position(), ps.position);
  put(out->mutable_velocity(), ps.velocity);
  put(out->mutable_angular_velocity(), ps.angular_velocity);
  put(out->mutable_contact_force(), ps.contact_force);
}

bool serve(zmq::context_t& ctx, const std::string& endpoint, const std::string& contact_model,
           std::chrono::milliseconds idle_timeout) {
  DemService service(contact_model);
  zmq::socket_t socket(ctx, zmq::socket_type::rep);
  socket.set(zmq::sockopt::linger, 0);
  socket.bind(endpoint);
  return lbmdem::serve(
      socket, [&](const pb::Envelope& r, lbmdem::ServeResult& res) { return service.handle(r, res); }, idle_timeout);
}

}  // namespace dem_service
