// libFuzzer target: dem_server's message decoding and handling (dem_server/service).
// The first input byte picks the contact model the DemService runs (dem_server --contact), from
// the models this build has ("linear", "jkr", ...); the rest is a session of up to 8 messages
// (fuzz_common.hpp), each taken through the server loop's steps. Contract: every message gets a
// reply; nothing crashes, trips a sanitizer or hangs.
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "dem_service.hpp"
#include "fuzz_common.hpp"

namespace {

namespace pb = lbmdem::pb;

// Work limits (off with LBMDEM_FUZZ_NO_LIMITS=1): valid protocol, too much work per iteration.
constexpr int kMaxParticles = 64;
constexpr int kMaxWalls = 16;
constexpr std::int64_t kMaxSubsteps = 4096;  // steps x sub-steps per advance

const std::vector<std::string>& models() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> out;
    for (const auto& m : dem::DemSystem::available_contact_models()) out.push_back(m.name);
    return out;
  }();
  return names;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 1) return 0;
  const std::string& model = models()[data[0] % models().size()];
  dem_service::DemService service(model);
  lbmdem::ServeResult result;
  std::int64_t clock = 0;  // the DEM clock, as the replies report it
  int substeps = 0;        // sub-steps per step of the last accepted set-up
  auto handler = [&](const pb::Envelope& r, lbmdem::ServeResult& res) { return service.handle(r, res); };
  auto admit = [&](const pb::Envelope& r) {
    if (!lbmdem_fuzz::limits_on()) return true;
    if (r.has_setup() && r.setup().has_dem()) {
      const auto& s = r.setup().dem();
      if (s.particles().id_size() > kMaxParticles || s.walls_size() > kMaxWalls) return false;
    }
    if (r.has_advance()) {
      // Limit only advances the server would carry out, so that its own checks still see every
      // malformed request.
      const auto& a = r.advance();
      std::int64_t target = 0;
      if (a.steps() >= 1 && a.substeps() == substeps && substeps > 0 &&
          !__builtin_add_overflow(clock, a.steps(), &target) && target == r.step() &&
          a.steps() > kMaxSubsteps / substeps)
        return false;
    }
    return true;
  };
  for (const auto msg : lbmdem_fuzz::split_messages(data + 1, size - 1)) {
    pb::Envelope reply;
    if (!lbmdem_fuzz::serve_one(msg, handler, admit, result, &reply)) break;
    if (reply.status().code() == pb::Status::OK && reply.has_ack()) {
      pb::Envelope request;  // an accepted set-up: the clock restarts
      if (request.ParseFromArray(msg.data(), static_cast<int>(msg.size())) && request.has_setup()) {
        clock = 0;
        substeps = request.setup().dem().substeps_per_step();
      }
    }
    if (reply.status().code() == pb::Status::OK && reply.has_advanced()) clock = reply.advanced().step();
    if (result.stop) break;
  }
  return 0;
}
