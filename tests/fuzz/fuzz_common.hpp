// Shared pieces of the libFuzzer targets (tests/fuzz/README.md).
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <exception>
#include <string>
#include <string_view>
#include <vector>

#include <google/protobuf/stubs/logging.h>

#include "transport.hpp"

namespace lbmdem_fuzz {

namespace pb = lbmdem::pb;

// Protobuf logs every string field with invalid UTF-8 it refuses; a fuzzer makes many.
inline const bool kQuietProtobuf = [] {
  google::protobuf::SetLogHandler(nullptr);
  return true;
}();

// LBMDEM_FUZZ_NO_LIMITS=1 in the environment turns off the work limits the targets put on
// requests (lattice size, step counts, ...), to replay an input exactly as a server would see it.
inline bool limits_on() {
  static const bool on = [] {
    const char* v = std::getenv("LBMDEM_FUZZ_NO_LIMITS");
    return !(v && *v && std::string_view(v) != "0");
  }();
  return on;
}

// A fuzz input is a session: up to `max_messages` messages, each a 2-byte little-endian length
// followed by that many bytes (the last one takes whatever is left). The first message of a
// one-message input is therefore the raw bytes after the 2-byte length.
inline std::vector<std::string_view> split_messages(const std::uint8_t* data, std::size_t size,
                                                    std::size_t max_messages = 8) {
  std::vector<std::string_view> out;
  const char* p = reinterpret_cast<const char*>(data);
  while (size >= 2 && out.size() < max_messages) {
    std::size_t len = std::size_t(data[0]) | (std::size_t(data[1]) << 8);
    data += 2, p += 2, size -= 2;
    if (len > size) len = size;
    out.emplace_back(p, len);
    data += len, p += len, size -= len;
  }
  return out;
}

// Encodes a session in the format split_messages reads (for the seed generator).
inline std::string join_messages(const std::vector<std::string>& messages) {
  std::string out;
  for (const auto& m : messages) {
    const std::size_t len = m.size() > 0xffff ? 0xffff : m.size();
    out.push_back(static_cast<char>(len & 0xff));
    out.push_back(static_cast<char>(len >> 8));
    out.append(m, 0, len);
  }
  return out;
}

// What the server loop (lbmdem::serve, common/transport.cpp) does with one received message:
// lbmdem::answer (the same function), then the work left for after the reply.
// `admit(request)` is called on a decoded request before the handler: returning false skips the
// message (a request within the protocol but too much work for a fuzzer, see limits_on()).
// Returns false when the message was skipped.
template <class Handler, class Admit>
bool serve_one(std::string_view bytes, Handler&& handler, Admit&& admit, lbmdem::ServeResult& result,
               pb::Envelope* reply_out = nullptr) {
  std::string out;
  if (!lbmdem::answer(bytes, handler, result, &out, admit, reply_out)) return false;
  lbmdem::run_after_reply(result);  // the loop runs it after sending the reply
  return true;
}

}  // namespace lbmdem_fuzz
