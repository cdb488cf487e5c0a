// ZeroMQ transport for coupling envelopes: the only place, with the server codecs, that knows
// sockets. Strict request/reply (REQ on the coordinator, REP on each server); every wait has a
// timeout; every reply is checked for protocol version, sequence echo and status.
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <stdexcept>
#include <string>
#include <string_view>

#include <zmq.hpp>

#include "coupling.pb.h"

namespace lbmdem {

namespace pb = ::lbmdem::coupling;

inline constexpr pb::Version kProtocolVersion = pb::CURRENT;

// A server failed: died, timed out, answered nonsense or an error. Names the server and step.
class PeerError : public std::runtime_error {
 public:
  PeerError(const std::string& server, std::int64_t step, const std::string& what)
      : std::runtime_error(server + " at step " + std::to_string(step) + ": " + what),
        server_(server),
        step_(step),
        detail_(what) {}
  const std::string& server() const { return server_; }
  std::int64_t step() const { return step_; }
  const std::string& detail() const { return detail_; }  // what went wrong, without server and step

 private:
  std::string server_;
  std::int64_t step_;
  std::string detail_;
};

// The process's single ZeroMQ context.
zmq::context_t& process_context();

// Coordinator side: one REQ socket to one server.
class Client {
 public:
  // `alive` is called between short waits; it throws (e.g. PeerError) when the peer is known dead.
  Client(zmq::context_t& ctx, std::string server_name, const std::string& endpoint, std::chrono::milliseconds timeout,
         std::function<void()> alive = {});
  // Sends `request` (version and sequence filled in) and returns the checked reply. Throws
  // PeerError on timeout, garbled reply, wrong version, wrong sequence or an error status.
  pb::Envelope request(pb::Envelope request);
  // request() in two halves, so that work can run while the server computes: send() one
  // request, then receive() its reply (the same checks and timeout, counted from the send).
  void send(pb::Envelope request);
  pb::Envelope receive();
  const std::string& server_name() const { return name_; }
  void set_timeout(std::chrono::milliseconds t) { timeout_ = t; }

 private:
  std::string name_;
  zmq::socket_t socket_;
  std::chrono::milliseconds timeout_;
  std::function<void()> alive_;
  std::uint64_t sequence_ = 0;
  std::int64_t sent_step_ = 0;  // the step of the request awaiting its reply
  std::chrono::steady_clock::time_point deadline_;
};

// Server side: a handler maps a decoded request to a reply body; the loop fills in version,
// sequence, step and status. A handler that throws produces an error reply; a message that does
// not decode is answered with an error reply, never a crash.
struct ServeResult {
  bool stop = false;  // set by the handler after a shutdown request
  // Work the handler leaves for after its reply is sent (the fluid's sweep, overlapping the
  // coordinator's exchange with the DEM). Runs before the next request is read; if it throws,
  // that next request is answered with an error reply carrying the message.
  std::function<void()> after_reply;
  std::string failed_after_reply;  // set by the loop: what after_reply threw (then sticky)
};
using Handler = std::function<pb::Envelope(const pb::Envelope& request, ServeResult& result)>;

// Serves on an already bound REP socket until a handler sets stop. `idle_timeout` > 0: give up
// (return false) when no request arrives for that long (the coordinator is gone).
bool serve(zmq::socket_t& socket, const Handler& handler,
           std::chrono::milliseconds idle_timeout = std::chrono::milliseconds(0));

// One received message -> its reply, serialised into *out: decode (or an error reply), refuse a
// wrong protocol version, run the handler inside a try/catch (a throw becomes an error reply),
// fill in version, sequence, step and status. After a failed after_reply every request is
// refused (a shutdown still sets stop). The server loop's step, also run by the fuzz targets.
// `admit` (optional) sees a decoded request before the handler: false skips it (returns false,
// nothing written). The caller sends *out, then calls run_after_reply(result).
bool answer(std::string_view bytes, const Handler& handler, ServeResult& result, std::string* out,
            const std::function<bool(const pb::Envelope&)>& admit = {}, pb::Envelope* reply_out = nullptr);

// Runs and clears result.after_reply; what it throws goes to result.failed_after_reply.
void run_after_reply(ServeResult& result);

// Replies for the server loop.
pb::Envelope error_reply(const pb::Envelope& request, const std::string& message);

}  // namespace lbmdem
