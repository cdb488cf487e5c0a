// libFuzzer target: the STL reader (geometry/src/stl.cpp), either format.
// Contract under test: any bytes either give a Surface that passes surface_problem, or throw
// geom::GeometryError. Any other exception escapes and aborts (a finding), as do crashes,
// sanitizer reports, hangs and unbounded allocations. A surface that is read is also written back
// as binary STL, which may refuse it (a coordinate beyond a float) only with GeometryError.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "geometry/mesh.hpp"
#include "geometry/stl.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  try {
    const geom::Surface s = geom::parse_stl(bytes, "fuzz.stl", "fuzz");
    if (s.triangles.empty() || geom::surface_problem(s)) std::abort();
    (void)geom::stl_binary_bytes(s);
  } catch (const geom::GeometryError&) {
    // refused with a message: the expected outcome for bad input
  }
  return 0;
}
