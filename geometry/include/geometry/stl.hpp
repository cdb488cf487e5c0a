// STL files (ASCII and binary) read into a Surface, and a Surface written as binary STL.
// No sockets, no protobuf.
//
// Reading: the corners are welded on the file's own coordinates (bit-identical corners become one
// vertex), then moved by the StlTransform, then checked with surface_problem. The winding of each
// facet decides which side is the fluid ((b - a) x (c - a) points into the fluid, out of the solid:
// the usual outward, counter-clockwise STL convention); the facet normal stored in the file is
// ignored.
//
// Format detection: binary when the size is at least 84 bytes and equals 84 + 50 * (the uint32
// little-endian count at offset 80), whatever the 80-byte header says (many binary files start
// with "solid"). Otherwise ASCII when the first token is "solid" (any case) and the bytes hold no
// NUL (a binary file whose size disagrees with its count is so reported, even if its header
// starts with "solid"). Anything else is refused.
//
// ASCII: keywords in any case, any whitespace (line breaks included) between tokens; the name
// after "solid" and after "endsolid" is the rest of its line and is ignored. Each facet is exactly
//   facet normal nx ny nz / outer loop / vertex x y z (3 times) / endloop / endfacet.
// Several solid ... endsolid blocks in one file are accepted: all their facets go into the one
// Surface. Numbers are read in the C locale's format (std::from_chars, a leading '+' allowed);
// a NaN, an infinity or a value outside the range of a double is an error naming the line.
//
// Limits: at most kMaxStlTriangles triangles; an ASCII file never makes the reader allocate more
// than in proportion to its size.
//
// Units: whatever the file's are; StlTransform::scale converts them to m.
#pragma once

#include <cstddef>
#include <stdexcept>
#include <string>
#include <string_view>

#include "geometry/mesh.hpp"

namespace geom {

// Every message starts with the source (the file path, or what parse_stl was given) and says what
// is wrong, naming the triangle (0-based, "triangle 12") or the ASCII line ("line 7") where one is
// at fault.
class GeometryError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// p' = scale * p + offset, applied to the welded vertices. scale must be finite and positive
// (a negative one would turn the surface inside out).
struct StlTransform {
  double scale = 1.0;
  Vec3 offset{0, 0, 0};
};

inline constexpr std::size_t kMaxStlTriangles = 50'000'000;

// The bytes of an STL file as a Surface called `name`; `source` starts every error message.
// No file I/O.
Surface parse_stl(std::string_view bytes, const std::string& source, const std::string& name,
                  const StlTransform& transform = {});

// The largest STL file read_stl reads: 1 GiB, some 21 million triangles in binary.
inline constexpr long long kLargestStlFile = 1LL << 30;

// Reads the file at `path` and parses it (messages start with the path; a file that cannot be read
// gives the operating system's reason).
Surface read_stl(const std::string& path, const std::string& name, const StlTransform& transform = {});

// The surface as binary STL: an 80-byte header (not starting with "solid"), the count, and per
// triangle the unit winding normal (zero for a degenerate one), the three corners as 32-bit floats
// and a zero attribute. Refuses (GeometryError naming the surface) a surface with a bad vertex
// index, a non-finite vertex, a coordinate beyond the range of a float or more than 2^32 - 1
// triangles.
std::string stl_binary_bytes(const Surface& s);

// stl_binary_bytes written to `path` (GeometryError naming the path and the reason on failure).
void write_stl_binary(const std::string& path, const Surface& s);

}  // namespace geom
