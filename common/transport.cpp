#include "transport.hpp"

#include <algorithm>
#include <cerrno>

namespace lbmdem {

zmq::context_t& process_context() {
  static zmq::context_t ctx(1);
  return ctx;
}

Client::Client(zmq::context_t& ctx, std::string server_name, const std::string& endpoint,
               std::chrono::milliseconds timeout, std::function<void()> alive)
    : name_(std::move(server_name)), socket_(ctx, zmq::socket_type::req), timeout_(timeout), alive_(std::move(alive)) {
  socket_.set(zmq::sockopt::linger, 0);
  // A signal that arrives during the call interrupts it (EINTR): the connect is tried again.
  for (int attempt = 0;; ++attempt) {
    try {
      socket_.connect(endpoint);
      break;
    } catch (const zmq::error_t& e) {
      if (e.num() == EINTR && attempt < 100) continue;
      throw PeerError(name_, 0, "cannot connect to " + endpoint + ": " + e.what());
    }
  }
}

pb::Envelope Client::request(pb::Envelope request) {
  send(std::move(request));
  return receive();
}

void Client::send(pb::Envelope request) {
  const std::int64_t step = request.step();
  sent_step_ = step;
  request.set_protocol_version(kProtocolVersion);
  request.set_sequence(++sequence_);
  std::string bytes;
  request.SerializeToString(&bytes);
  try {
    // REQ socket: send never blocks long (messages queue until connected), but bound it anyway.
    zmq::pollitem_t out{socket_.handle(), 0, ZMQ_POLLOUT, 0};
    int ready = 0;
    for (int attempt = 0;; ++attempt) {  // a signal during the wait (EINTR): wait again
      try {
        ready = zmq::poll(&out, 1, timeout_);
        break;
      } catch (const zmq::error_t& e) {
        if (e.num() != EINTR || attempt >= 100) throw;
      }
    }
    if (ready <= 0) throw PeerError(name_, step, "could not send within " + std::to_string(timeout_.count()) + " ms");
    socket_.send(zmq::buffer(bytes), zmq::send_flags::none);
    deadline_ = std::chrono::steady_clock::now() + timeout_;
  } catch (const zmq::error_t& e) {
    throw PeerError(name_, step, std::string("transport error: ") + e.what());
  }
}

pb::Envelope Client::receive() {
  const std::int64_t step = sent_step_;
  try {
    // Wait in short slices so a dead child is noticed long before the timeout. Past the
    // deadline one more look without waiting: a reply that came while the caller worked between
    // send() and receive() is still taken.
    zmq::message_t reply;
    for (;;) {
      const auto left =
          std::chrono::duration_cast<std::chrono::milliseconds>(deadline_ - std::chrono::steady_clock::now());
      zmq::pollitem_t in{socket_.handle(), 0, ZMQ_POLLIN, 0};
      const auto slice = std::clamp(left, std::chrono::milliseconds(0), std::chrono::milliseconds(50));
      int ready = 0;
      try {
        ready = zmq::poll(&in, 1, slice);
      } catch (const zmq::error_t& e) {
        if (e.num() != EINTR) throw;
        // A signal: let the owner decide (it throws when the run is to stop), else wait on.
      }
      if (ready > 0 && socket_.recv(reply, zmq::recv_flags::dontwait)) break;
      if (left.count() <= 0)
        throw PeerError(name_, step, "no reply within " + std::to_string(timeout_.count()) + " ms");
      if (alive_) alive_();
    }
    pb::Envelope env;
    if (!env.ParseFromArray(reply.data(), static_cast<int>(reply.size())))
      throw PeerError(name_, step,
                      "garbled reply (" + std::to_string(reply.size()) + " bytes that do not decode as an Envelope)");
    if (env.protocol_version() != kProtocolVersion)
      throw PeerError(name_, step,
                      "protocol version " + std::to_string(env.protocol_version()) + " in reply, expected " +
                          std::to_string(kProtocolVersion));
    if (env.sequence() != sequence_)
      throw PeerError(
          name_, step,
          "reply echoes sequence " + std::to_string(env.sequence()) + ", expected " + std::to_string(sequence_));
    if (env.status().code() != pb::Status::OK) throw PeerError(name_, step, "error reply: " + env.status().message());
    return env;
  } catch (const zmq::error_t& e) {
    throw PeerError(name_, step, std::string("transport error: ") + e.what());
  }
}

pb::Envelope error_reply(const pb::Envelope& request, const std::string& message) {
  pb::Envelope reply;
  reply.set_protocol_version(kProtocolVersion);
  reply.set_sequence(request.sequence());
  reply.set_step(request.step());
  reply.mutable_status()->set_code(pb::Status::ERROR);
  reply.mutable_status()->set_message(message);
  return reply;
}

void run_after_reply(ServeResult& result) {
  if (!result.after_reply) return;
  const std::function<void()> work = std::move(result.after_reply);
  result.after_reply = nullptr;
  try {
    work();
  } catch (const std::exception& e) {
    result.failed_after_reply = e.what();
    if (result.failed_after_reply.empty()) result.failed_after_reply = "unnamed error";
  }
}

bool answer(std::string_view bytes, const Handler& handler, ServeResult& result, std::string* out,
            const std::function<bool(const pb::Envelope&)>& admit, pb::Envelope* reply_out) {
  pb::Envelope request, reply;
  const bool decoded = request.ParseFromArray(bytes.data(), static_cast<int>(bytes.size()));
  if (!result.failed_after_reply.empty()) {
    // Nothing more is computed; a shutdown still ends the loop (with the error as its reply).
    if (decoded && request.has_shutdown()) result.stop = true;
    reply = error_reply(request, "the work left after an earlier reply failed: " + result.failed_after_reply);
  } else if (!decoded) {
    reply = error_reply(request,
                        "malformed message: " + std::to_string(bytes.size()) + " bytes do not decode as an Envelope");
  } else if (request.protocol_version() != kProtocolVersion) {
    reply = error_reply(request, "protocol version " + std::to_string(request.protocol_version()) +
                                     " not supported, this server speaks " + std::to_string(kProtocolVersion));
  } else {
    if (admit && !admit(request)) return false;
    try {
      reply = handler(request, result);
      reply.set_protocol_version(kProtocolVersion);
      reply.set_sequence(request.sequence());
      if (reply.step() == 0) reply.set_step(request.step());
      if (!reply.has_status()) reply.mutable_status()->set_code(pb::Status::OK);
    } catch (const std::exception& e) {
      reply = error_reply(request, e.what());
    }
  }
  reply.set_protocol_version(kProtocolVersion);  // also on error replies to malformed requests
  reply.SerializeToString(out);
  if (reply_out) *reply_out = std::move(reply);
  return true;
}

bool serve(zmq::socket_t& socket, const Handler& handler, std::chrono::milliseconds idle_timeout) {
  auto last = std::chrono::steady_clock::now();
  ServeResult result;
  while (!result.stop) {
    zmq::pollitem_t in{socket.handle(), 0, ZMQ_POLLIN, 0};
    const auto slice = std::chrono::milliseconds(200);
    if (zmq::poll(&in, 1, slice) <= 0) {
      if (idle_timeout.count() > 0 && std::chrono::steady_clock::now() - last > idle_timeout) return false;
      continue;
    }
    zmq::message_t msg;
    if (!socket.recv(msg, zmq::recv_flags::dontwait)) continue;
    last = std::chrono::steady_clock::now();
    std::string bytes;
    answer(std::string_view(static_cast<const char*>(msg.data()), msg.size()), handler, result, &bytes);
    socket.send(zmq::buffer(bytes), zmq::send_flags::none);
    run_after_reply(result);
    last = std::chrono::steady_clock::now();
  }
  return true;
}

}  // namespace lbmdem
