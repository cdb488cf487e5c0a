// dem_server's codec and request handling: protocol envelopes <-> the DEM library's plain
// structs. Lifecycle: hello -> setup -> (advance | snapshot)* -> shutdown.
#pragma once

#include <chrono>
#include <memory>
#include <string>

#include <zmq.hpp>

#include "dem/dem.hpp"
#include "transport.hpp"

namespace dem_service {

inline constexpr const char* kServerName = "dem_server";

class DemService {
 public:
  explicit DemService(std::string contact_model = std::string(dem::kLinear));
  lbmdem::pb::Envelope handle(const lbmdem::pb::Envelope& request, lbmdem::ServeResult& result);

 private:
  lbmdem::pb::Envelope on_setup(const lbmdem::pb::DemSetup& setup);
  lbmdem::pb::Envelope on_advance(const lbmdem::pb::Envelope& request);
  lbmdem::pb::Envelope on_checkpoint();
  lbmdem::pb::Envelope on_restore(const lbmdem::pb::Restore& request);
  void fill_states(lbmdem::pb::ParticleStates* out) const;

  std::string contact_model_;
  bool adhesive_ = false;
  std::unique_ptr<dem::DemSystem> system_;
  int substeps_per_step_ = 0;
  std::int64_t step_ = 0;
};

// The setup's contact parameters, one field of DemSetup per entry of dem::kContactParams (same
// name), taken as they are (0 where the message leaves a field out).
dem::ContactParams contact_params(const lbmdem::pb::DemSetup& setup);

// Binds a REP socket on `endpoint` and serves until shutdown (false: coordinator went silent).
bool serve(zmq::context_t& ctx, const std::string& endpoint, const std::string& contact_model,
           std::chrono::milliseconds idle_timeout = std::chrono::milliseconds(0));

}  // namespace dem_service
