#include "coupling_loop.hpp"

#include <algorithm>
#include <chrono>

#include "coupling_step.hpp"
#include "transport.hpp"
#include "units.hpp"

namespace coord {

namespace pb = lbmdem::pb;

namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

lbmdem::LatticeUnits units_of(const ResolvedScene& s) {
  lbmdem::LatticeUnits u;
  u.dx = s.fluid.dx;
  u.dt = s.fluid.dt;
  u.rho0 = s.fluid.rho0;
  u.origin = s.origin;
  return u;
}

}  // namespace

void CouplingLoop::advance() {
  if (servers_.direct)
    direct_to_next_event();
  else if (s_.has_particles)
    hub_step();
  else
    fluid_to_next_event();
}

void CouplingLoop::fluid_to_next_event() {
  const std::int64_t target = timeline_.next_event(st_.step);
  pb::Envelope env;
  env.set_step(target);
  auto* adv = env.mutable_advance();
  adv->set_steps(target - st_.step);
  adv->set_health(true);  // the target is an event
  const auto t_req = Clock::now();
  const pb::Envelope reply = servers_.fluid.request(env);
  ledger_.fluid_wait += seconds_since(t_req);
  if (!reply.has_advanced() || reply.advanced().step() != target)
    throw lbmdem::PeerError(
        servers_.fluid.name, target,
        "reply is for step " + std::to_string(reply.advanced().step()) + ", expected " + std::to_string(target));
  ledger_.fluid_seconds += reply.advanced().compute_seconds();
  ledger_.fluid_request_compute += reply.advanced().compute_seconds() - reply.advanced().deferred_seconds();
  checks_.fluid_health(reply.advanced().health(), target);
  st_.step = target;
}

// The hub's halves of a coupling step: a request to the fluid server, which answers with the
// loads before its sweep (except at events) and sweeps while the DEM advances; and a request
// to the DEM server. A scene without fluid has no fluid half (the loads stay empty).
class CouplingLoop::HubHalves final : public lbmdem::StepHalves {
 public:
  HubHalves(CouplingLoop& loop, bool event) : l_(loop), event_(event) {}

  pb::HydroLoads fluid_loads(std::int64_t target) override {
    if (!l_.s_.has_fluid) return l_.st_.loads;
    pb::Envelope env;
    env.set_step(target);
    auto* adv = env.mutable_advance();
    adv->set_steps(target - l_.st_.step);
    adv->set_health(event_);
    *adv->mutable_particles() = lbmdem::states_to_lattice(l_.st_.states, units_of(l_.s_));
    const auto t_req = Clock::now();
    const pb::Envelope reply = l_.servers_.fluid.request(env);
    l_.ledger_.fluid_wait += seconds_since(t_req);
    const auto& a = reply.advanced();
    if (!reply.has_advanced() || a.step() != target)
      throw lbmdem::PeerError(l_.servers_.fluid.name, target,
                              "reply is for step " + std::to_string(a.step()) + ", expected " + std::to_string(target));
    l_.ledger_.fluid_seconds += a.compute_seconds();
    l_.ledger_.fluid_request_compute += a.compute_seconds() - a.deferred_seconds();
    if (l_.split_dem_seconds_ >= 0) l_.ledger_.dem_overlapped += std::min(l_.split_dem_seconds_, a.deferred_seconds());
    l_.split_dem_seconds_ = -1;
    l_.fluid_split_ = a.completes_after_reply();
    if (event_) l_.checks_.fluid_health(a.health(), target);
    const auto& loads = a.loads();
    const int n = l_.st_.states.id_size();
    ++l_.st_.coupled_requests;
    if (loads.id_size() != n || loads.force_size() != 3 * n || loads.torque_size() != 3 * n)
      throw lbmdem::PeerError(l_.servers_.fluid.name, target,
                              "returned hydrodynamic loads for " + std::to_string(loads.id_size()) +
                                  " particles, expected " + std::to_string(n));
    l_.st_.loads = lbmdem::loads_to_si(loads, units_of(l_.s_));
    return l_.st_.loads;
  }
  void dem_send(const pb::Envelope& request) override {
    t_dem_ = Clock::now();
    l_.servers_.dem.check_alive();
    l_.servers_.dem.client->send(request);
  }
  void fluid_finish() override {}  // the fluid server sweeps on its own after its reply
  pb::Envelope dem_receive() override {
    pb::Envelope reply = l_.servers_.dem.client->receive();
    l_.ledger_.dem_wait += seconds_since(t_dem_);
    return reply;
  }

 private:
  CouplingLoop& l_;
  const bool event_;  // health and contact pairs are asked for
  Clock::time_point t_dem_;
};

void CouplingLoop::hub_step() {
  const std::int64_t target = st_.step + 1;
  const bool event = target == timeline_.next_event(st_.step);
  HubHalves halves(*this, event);
  // 1-4, and 5 judged (contact pairs only at report and output steps).
  lbmdem::StepOutcome o = lbmdem::coupling_step(halves, target, st_.states.id_size(), checks_.dem_limits(), event);
  if (o.dem_failure) std::rethrow_exception(o.dem_failure);
  checks_.dem_reply(o.dem_reply, target);  // 5. refuse a reply whose step, sub-steps or clock differ
  const auto& a = o.dem_reply.advanced();
  ledger_.dem_seconds += a.compute_seconds();
  if (fluid_split_) split_dem_seconds_ = a.compute_seconds();
  st_.states = a.particles();
  if (event) {
    st_.contact_pairs.assign(a.contact_pairs().begin(), a.contact_pairs().end());
    st_.wall_contacts.assign(a.wall_contacts().begin(), a.wall_contacts().end());
  }
  st_.max_particle_speed = std::max(st_.max_particle_speed, lbmdem::max_particle_speed(st_.states));
  st_.step = target;
}

// The direct path: one request takes the fluid server to the next event, the fluid server
// exchanging loads and states with the DEM server at every step in between (fluid_service.cpp,
// on_coupled_advance). It judges each DEM reply as StepChecks::dem_reply does (judge_dem_reply), only
// to stop early; the last reply comes back here and is checked here, with this loop's messages.
void CouplingLoop::direct_to_next_event() {
  const std::int64_t target = timeline_.next_event(st_.step);
  servers_.direct_target = target;
  pb::Envelope env;
  env.set_step(target);
  auto* adv = env.mutable_advance();
  adv->set_steps(target - st_.step);
  adv->set_health(true);  // the target is an event
  const lbmdem::LatticeUnits units = units_of(s_);
  *adv->mutable_particles() = lbmdem::states_to_lattice(st_.states, units);
  auto* link = adv->mutable_dem_link();
  link->set_endpoint(servers_.dem.endpoint);
  link->set_dx(units.dx);
  link->set_dt(units.dt);
  link->set_rho0(units.rho0);
  for (double o : units.origin) link->add_origin(o);
  const lbmdem::DemLimits limits = checks_.dem_limits();  // the rules the hub applies
  link->set_substeps(limits.substeps);
  link->set_timeout_seconds(servers_.timeout_seconds());
  link->set_max_overlap_ratio(limits.max_overlap_ratio);
  link->set_max_particle_speed(limits.max_particle_speed);
  link->set_batch_seconds(opt_.direct_batch_seconds);
  link->set_contacts_at_end(true);  // contact pairs at report and output steps
  // The fluid's reply is due within the batch time + its last step + one DEM wait (each up to
  // the timeout): twice the timeout, the batch time and a margin.
  const auto timeout = std::chrono::milliseconds(long(1000 * servers_.timeout_seconds()));
  servers_.fluid.client->set_timeout(2 * timeout + std::chrono::milliseconds(long(1000 * opt_.direct_batch_seconds)) +
                                     std::max(std::chrono::milliseconds(1000), timeout / 10));
  const auto t_req = Clock::now();
  pb::Envelope reply;
  try {
    reply = servers_.fluid.request(env);
  } catch (...) {
    servers_.fluid.client->set_timeout(timeout);
    servers_.direct_target = -1;
    throw;
  }
  servers_.fluid.client->set_timeout(timeout);
  servers_.direct_target = -1;
  ledger_.fluid_wait += seconds_since(t_req);
  ++st_.coupled_requests;
  const auto& a = reply.advanced();
  const auto& c = a.coupled();
  const std::int64_t reached = a.step();
  if (!reply.has_advanced() || !a.has_coupled() || reached < st_.step || reached > target ||
      (reached == st_.step && c.fluid_failure().empty()))
    throw lbmdem::PeerError(servers_.fluid.name, target,
                            "reply to a coupled advance is for step " + std::to_string(reached) + ", expected " +
                                std::to_string(st_.step + 1) + " to " + std::to_string(target));
  ledger_.fluid_seconds += a.compute_seconds();
  // The request's wall time that is neither the fluid's compute nor its waits for the DEM and
  // codec work for it: the coordinator <-> fluid hop (fluid_wait_overhead_seconds).
  ledger_.fluid_request_compute +=
      a.compute_seconds() - a.deferred_seconds() + c.dem_wait_seconds() + c.codec_seconds();
  ledger_.dem_seconds += c.dem_compute_seconds();
  ledger_.dem_wait += c.dem_wait_seconds();
  ledger_.dem_overlapped += c.dem_overlapped_seconds();
  ledger_.link_codec += c.codec_seconds();
  // What the hub has taken in by the time it comes to the DEM's last reply `dem`: the replies
  // before it (their maxima, the latest one's health). Then `dem` is taken as the hub takes a
  // reply: checked (its overlap and health counted), its states and their speed.
  st_.max_overlap = std::max(st_.max_overlap, c.max_overlap_ratio());
  st_.max_particle_speed = std::max(st_.max_particle_speed, c.max_particle_speed());
  if (c.has_previous_health()) st_.dem_health = c.previous_health();
  st_.loads = c.loads();  // those of step `reached`, as on the hub whatever follows
  auto take_dem = [&](std::int64_t at) {
    pb::Envelope dem_reply;
    dem_reply.set_step(c.dem_step());
    if (c.has_dem()) *dem_reply.mutable_advanced() = c.dem();
    checks_.dem_reply(dem_reply, at);  // 5. refuse a reply whose step, sub-steps or clock differ
    st_.states = c.dem().particles();
    st_.max_particle_speed = std::max(st_.max_particle_speed, lbmdem::max_particle_speed(st_.states));
  };
  if (!c.dem_failure().empty()) {  // the DEM's request of step `reached` failed; `dem` is step reached - 1's
    st_.step = reached - 1;
    if (c.has_dem()) take_dem(reached - 1);
    if (reached == target) checks_.fluid_health(a.health(), target);  // the hub checks it first
    throw lbmdem::PeerError(servers_.dem.name, reached, c.dem_failure());
  }
  if (!c.fluid_failure().empty()) {  // step `reached` was completed by both; the fluid failed in the next
    st_.step = reached;
    if (c.has_dem()) take_dem(reached);
    throw lbmdem::PeerError(servers_.fluid.name, reached + 1, "error reply: " + c.fluid_failure());
  }
  st_.step = reached - 1;  // until step `reached` passes the hub's checks
  if (reached == target) checks_.fluid_health(a.health(), target);
  take_dem(reached);
  if (reached == target) {
    st_.contact_pairs.assign(c.dem().contact_pairs().begin(), c.dem().contact_pairs().end());
    st_.wall_contacts.assign(c.dem().wall_contacts().begin(), c.dem().wall_contacts().end());
  }
  st_.step = reached;
}

}  // namespace coord
