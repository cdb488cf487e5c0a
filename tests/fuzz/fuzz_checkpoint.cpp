// libFuzzer target: the checkpoint reader (coordinator/checkpoint.cpp, parse_checkpoint), which
// `coordinator resume` runs on DIR/checkpoint.pb before anything in DIR changes.
// Contract under test: any bytes either give a resume point or throw coord::InputError. The
// first byte picks how the rest is taken: odd, as the file's bytes (checksum and all); even, as
// a Checkpoint without its checksum, sealed with a valid one first, so that the fuzzer reaches
// the format, scene and identity checks behind the checksum.
#include <cstddef>
#include <cstdint>
#include <string>

#include "checkpoint.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  std::string bytes(reinterpret_cast<const char*>(data) + 1, size - 1);
  if (data[0] % 2 == 0) coord::seal_checkpoint(bytes);
  try {
    coord::ResolvedScene scene;
    std::int64_t every = 0;
    (void)coord::parse_checkpoint(bytes, "fuzz/checkpoint.pb", "/nonexistent/lbmdem-fuzz", scene, &every);
  } catch (const coord::InputError&) {
    // refused with a message: the expected outcome for bad input
  }
  return 0;
}
