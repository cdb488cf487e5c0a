// libFuzzer target: the scene parser and validator (coordinator/scene.cpp).
// Contract under test: any text either resolves to a scene or throws coord::InputError. Any other
// exception escapes and aborts (a finding), as do crashes, sanitizer reports, hangs and
// unbounded allocations. A scene that resolves is also printed as `coordinator check` would.
#include <cstddef>
#include <cstdint>
#include <sstream>
#include <string>

#include "scene.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    const coord::ResolvedScene scene = coord::parse_scene(text, "fuzz.pbtxt");
    std::ostringstream out;
    coord::print_check(scene, out);
    if (scene.has_fluid) (void)coord::fluid_memory_estimate(scene.fluid);
  } catch (const coord::InputError&) {
    // refused with a message: the expected outcome for bad input
  }
  return 0;
}
