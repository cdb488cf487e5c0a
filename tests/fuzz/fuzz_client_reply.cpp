// libFuzzer target: the coordinator's reply checking, lbmdem::Client::request (common/transport.cpp):
// decode the reply, refuse a wrong version, a wrong sequence echo or an error status, each as a
// PeerError. The check lives inside Client::request, which needs a socket, so this target runs
// the real function over an in-process ZeroMQ pair: a responder thread answers every request with
// the fuzz input's bytes. Contract: a reply is either returned (then it is OK, version CURRENT,
// sequence echoed) or refused with PeerError; nothing else escapes, nothing crashes.
#include <cerrno>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <mutex>
#include <string>
#include <thread>

#include "fuzz_common.hpp"
#include "transport.hpp"

namespace {

namespace pb = lbmdem::pb;

constexpr const char* kEndpoint = "inproc://lbmdem-fuzz-client-reply";

std::mutex g_mutex;
std::string g_reply;  // what the responder sends next

// Started once: binds the REP socket and answers each request with g_reply until the process ends.
void start_responder() {
  static std::once_flag once;
  std::call_once(once, [] {
    auto bound = std::make_shared<std::atomic<bool>>(false);
    std::thread([bound] {
      zmq::socket_t rep(lbmdem::process_context(), zmq::socket_type::rep);
      rep.set(zmq::sockopt::linger, 0);
      rep.bind(kEndpoint);
      bound->store(true);
      for (;;) {
        try {
          zmq::message_t request;
          if (!rep.recv(request, zmq::recv_flags::none)) continue;
          std::string bytes;
          {
            std::lock_guard<std::mutex> lock(g_mutex);
            bytes = g_reply;
          }
          rep.send(zmq::buffer(bytes), zmq::send_flags::none);
        } catch (const zmq::error_t& e) {
          if (e.num() == EINTR) continue;  // a signal (libFuzzer's): wait again
          break;                           // the context is terminated at process exit: close the socket and end
        }
      }
    }).detach();
    while (!bound->load()) std::this_thread::yield();
  });
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  start_responder();
  {
    std::lock_guard<std::mutex> lock(g_mutex);
    g_reply.assign(reinterpret_cast<const char*>(data), size);
  }
  // A fresh client per input: its first request carries sequence 1, so runs are reproducible.
  lbmdem::Client client(lbmdem::process_context(), "fuzz_server", kEndpoint, std::chrono::milliseconds(5000));
  pb::Envelope request;
  request.set_step(7);
  request.mutable_advance()->set_steps(1);
  try {
    const pb::Envelope reply = client.request(request);
    if (reply.protocol_version() != lbmdem::kProtocolVersion || reply.sequence() != 1 ||
        reply.status().code() != pb::Status::OK)
      std::abort();  // a reply the checks should have refused
  } catch (const lbmdem::PeerError& e) {
    if (e.server() != "fuzz_server" || e.step() != 7) std::abort();
  }
  return 0;
}
