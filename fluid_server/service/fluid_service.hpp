// fluid_server's codec and request handling: protocol envelopes <-> the fluid library's plain
// structs. The lifecycle a coordinator drives: hello -> setup -> (advance | snapshot)* -> shutdown.
// On the direct path (an Advance with dem_link) the service is also the DEM server's client for
// the steps of that request: loads out, states back, with the coordinator's per-step checks.
#pragma once

#include <chrono>
#include <memory>
#include <string>

#include <zmq.hpp>

#include "fluid/fluid.hpp"
#include "transport.hpp"

namespace fluid_service {

inline constexpr const char* kServerName = "fluid_server";

class FluidService {
 public:
  // `ctx`: the ZeroMQ context for the DEM link (none: an Advance with dem_link is refused).
  explicit FluidService(zmq::context_t* ctx = nullptr) : ctx_(ctx) {}
  lbmdem::pb::Envelope handle(const lbmdem::pb::Envelope& request, lbmdem::ServeResult& result);

 private:
  lbmdem::pb::Envelope on_setup(const lbmdem::pb::FluidSetup& setup);
  lbmdem::pb::Envelope on_advance(const lbmdem::pb::Envelope& request, lbmdem::ServeResult& result);
  lbmdem::pb::Envelope on_coupled_advance(const lbmdem::pb::Envelope& request);
  bool connect_dem(const std::string& endpoint, std::chrono::milliseconds timeout, lbmdem::pb::CoupledSteps* coupled);
  class DirectHalves;                                           // the direct path's halves of a coupling step
  void check_clock(const lbmdem::pb::Envelope& request) const;  // the advance's steps end at its step
  void read_particles(const lbmdem::pb::ParticleStates& ps);    // codec -> particles_
  void fill_loads(const lbmdem::pb::ParticleStates& ps, lbmdem::pb::HydroLoads* out) const;
  lbmdem::pb::Envelope on_snapshot(const lbmdem::pb::SnapshotRequest& request);
  lbmdem::pb::Envelope on_checkpoint();
  lbmdem::pb::Envelope on_restore(const lbmdem::pb::Restore& request);

  zmq::context_t* ctx_ = nullptr;
  std::unique_ptr<lbmdem::Client> dem_;  // the direct path's DEM link, kept between requests
  std::string dem_endpoint_;
  std::unique_ptr<fluid::FluidSolver> solver_;
  std::vector<fluid::ParticleState> particles_;  // reused buffer
  bool had_particles_ = false;
  double deferred_seconds_ = 0;  // end_step() time run after a reply, not yet reported
};

// Binds a REP socket on `endpoint` in `ctx` and serves until shutdown. Returns false when the
// coordinator went silent for `idle_timeout` (0 = wait forever).
bool serve(zmq::context_t& ctx, const std::string& endpoint,
           std::chrono::milliseconds idle_timeout = std::chrono::milliseconds(0));

}  // namespace fluid_service
