// libFuzzer target: fluid_server's message decoding and handling (fluid_server/service).
// An input is a session of up to 8 messages (fuzz_common.hpp: 2-byte length + bytes each); each
// goes through the same steps as the server loop (decode or error reply, version check, handler
// in the loop's try/catch) against one FluidService, so set-up, advance and snapshot are reached
// in order. Contract: every message gets a reply; nothing crashes, trips a sanitizer or hangs.
#include <cstddef>
#include <cstdint>
#include <climits>

#include "fluid_service.hpp"
#include "fuzz_common.hpp"

namespace {

namespace pb = lbmdem::pb;

// Work limits (off with LBMDEM_FUZZ_NO_LIMITS=1): requests that are valid protocol but ask for
// more computing than a fuzzer iteration can afford. They skip the rest of the session.
constexpr std::int64_t kMaxCells = 4096;         // lattice cells per set-up
constexpr std::int64_t kMaxCellSteps = 1 << 16;  // cells x steps per advance
constexpr int kMaxParticles = 64;
constexpr int kMaxSamplingPoints = 8;

// nx*ny*nz, saturated (three int32 factors can exceed int64); 0 when the server refuses the sizes.
std::int64_t lattice_cells(const pb::FluidSetup& s) {
  if (s.nx() <= 0 || s.ny() <= 0 || s.nz() <= 0) return 0;
  const __int128 c = __int128(s.nx()) * s.ny() * s.nz();
  return c > INT64_MAX ? INT64_MAX : std::int64_t(c);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  fluid_service::FluidService service;
  lbmdem::ServeResult result;
  std::int64_t cells = 0;  // lattice of the last accepted set-up
  std::int64_t clock = 0;  // the fluid clock, as the replies report it
  auto handler = [&](const pb::Envelope& r, lbmdem::ServeResult& res) { return service.handle(r, res); };
  auto admit = [&](const pb::Envelope& r) {
    if (!lbmdem_fuzz::limits_on()) return true;
    if (r.has_setup() && r.setup().has_fluid()) {
      const auto& s = r.setup().fluid();
      if (s.nx() > kMaxCells || s.ny() > kMaxCells || s.nz() > kMaxCells) return false;
      if (lattice_cells(s) > kMaxCells) return false;
      if (s.sampling_points() > kMaxSamplingPoints) return false;
    }
    if (r.has_advance()) {
      const auto& a = r.advance();
      if (a.particles().id_size() > kMaxParticles) return false;
      // Limit only advances the server would carry out (steps >= 1, clock + steps == step), so
      // that its own checks still see every malformed request.
      std::int64_t target = 0;
      if (a.steps() >= 1 && !__builtin_add_overflow(clock, a.steps(), &target) && target == r.step() &&
          a.steps() > kMaxCellSteps / (cells > 0 ? cells : 1))
        return false;
    }
    return true;
  };
  for (const auto msg : lbmdem_fuzz::split_messages(data, size)) {
    pb::Envelope reply;
    if (!lbmdem_fuzz::serve_one(msg, handler, admit, result, &reply)) break;
    if (reply.status().code() == pb::Status::OK && reply.has_ack()) {
      pb::Envelope request;  // an accepted set-up: remember its size for the limits
      if (request.ParseFromArray(msg.data(), static_cast<int>(msg.size())) && request.has_setup()) {
        cells = lattice_cells(request.setup().fluid());
        clock = 0;
      }
    }
    if (reply.status().code() == pb::Status::OK && reply.has_advanced()) clock = reply.advanced().step();
    if (result.stop) break;
  }
  return 0;
}
