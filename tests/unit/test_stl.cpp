// STL reading and writing (geometry/stl.hpp): both formats, welding, the transform, and the
// message of each refusal.
#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <bit>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>
#include <string>

#include "geometry/mesh.hpp"
#include "geometry/stl.hpp"

namespace {

namespace fs = std::filesystem;
using geom::Surface;
using geom::Vec3;

// A directory of its own for each test (removed at the end).
class TempDir {
 public:
  TempDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    std::random_device rd;
    path_ =
        fs::path(::testing::TempDir()) / ("lbmdem_test_stl_" + std::string(info->name()) + "_" + std::to_string(rd()));
    fs::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  std::string file(const std::string& name) const { return (path_ / name).string(); }

 private:
  fs::path path_;
};

void write_file(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary);
  out << bytes;
  ASSERT_TRUE(out.good()) << path;
}

// The surface as ASCII STL, the corners printed so that they read back bit for bit.
std::string ascii_text(const Surface& s) {
  std::ostringstream out;
  out.precision(17);
  out << "solid " << s.name << "\n";
  for (const auto& t : s.triangles) {
    out << "  facet normal 0 0 0\n    outer loop\n";
    for (const auto v : t)
      out << "      vertex " << s.vertices[v].x() << " " << s.vertices[v].y() << " " << s.vertices[v].z() << "\n";
    out << "    endloop\n  endfacet\n";
  }
  out << "endsolid " << s.name << "\n";
  return out.str();
}

// Same triangles, corner by corner, bit for bit (vertex numbering may differ).
void expect_same_triangles(const Surface& got, const Surface& want) {
  ASSERT_EQ(got.triangles.size(), want.triangles.size());
  for (std::size_t t = 0; t < want.triangles.size(); ++t)
    for (int k = 0; k < 3; ++k)
      EXPECT_EQ(got.vertices[got.triangles[t][k]], want.vertices[want.triangles[t][k]])
          << "triangle " << t << " corner " << k;
}

// parse_stl must refuse the bytes with a message that starts with the source and holds each part.
void expect_refused(const std::string& bytes, std::initializer_list<std::string> parts,
                    const geom::StlTransform& transform = {}) {
  try {
    (void)geom::parse_stl(bytes, "in.stl", "wall", transform);
    ADD_FAILURE() << "accepted:\n" << bytes.substr(0, 400);
  } catch (const geom::GeometryError& e) {
    const std::string msg = e.what();
    EXPECT_EQ(msg.rfind("in.stl: ", 0), 0u) << msg;
    for (const auto& p : parts) EXPECT_NE(msg.find(p), std::string::npos) << "no \"" << p << "\" in: " << msg;
  }
}

const std::string kQuad =
    "solid quad\n"           // 1
    " facet normal 0 0 1\n"  // 2
    "  outer loop\n"         // 3
    "   vertex 0 0 0\n"      // 4
    "   vertex 1 0 0\n"      // 5
    "   vertex 1 1 0\n"      // 6
    "  endloop\n"            // 7
    " endfacet\n"            // 8
    " facet normal 0 0 1\n"  // 9
    "  outer loop\n"         // 10
    "   vertex 0 0 0\n"      // 11
    "   vertex 1 1 0\n"      // 12
    "   vertex 0 1 0\n"      // 13
    "  endloop\n"            // 14
    " endfacet\n"            // 15
    "endsolid quad\n";       // 16

// The quad's text with line `line` (1-based) replaced.
std::string quad_with_line(int line, const std::string& replacement) {
  std::istringstream in(kQuad);
  std::string out, l;
  for (int n = 1; std::getline(in, l); ++n) out += (n == line ? replacement : l) + "\n";
  return out;
}

std::uint32_t u32_at(const std::string& bytes, std::size_t at) {
  std::uint32_t v;
  std::memcpy(&v, bytes.data() + at, 4);  // the test machines are little-endian, as the format
  return v;
}

TEST(Stl, AsciiRoundTripIsExactAndWelded) {
  TempDir dir;
  const Surface box = geom::box_surface("box", Vec3(-0.1, 1e-6, 1.0 / 3.0), Vec3(0.7, 0.2, 2.5));
  write_file(dir.file("box.stl"), ascii_text(box));
  const Surface got = geom::read_stl(dir.file("box.stl"), "obstacle");
  EXPECT_EQ(got.name, "obstacle");
  EXPECT_EQ(got.vertices.size(), 8u);
  expect_same_triangles(got, box);
}

TEST(Stl, BinaryRoundTripIsExactAndNormalsAreTheWindingOnes) {
  TempDir dir;
  const Surface box = geom::box_surface("box", Vec3(-0.25, 0.5, 1), Vec3(0.75, 1.5, 3.125));
  geom::write_stl_binary(dir.file("box.stl"), box);
  EXPECT_EQ(fs::file_size(dir.file("box.stl")), 84u + 50u * 12u);
  const Surface got = geom::read_stl(dir.file("box.stl"), "obstacle");
  EXPECT_EQ(got.vertices.size(), 8u);
  expect_same_triangles(got, box);

  const std::string bytes = geom::stl_binary_bytes(box);
  EXPECT_NE(bytes.substr(0, 5), "solid");
  EXPECT_EQ(u32_at(bytes, 80), 12u);
  for (std::size_t t = 0; t < 12; ++t) {
    const auto& tri = box.triangles[t];
    const Vec3 want =
        (box.vertices[tri[1]] - box.vertices[tri[0]]).cross(box.vertices[tri[2]] - box.vertices[tri[0]]).normalized();
    for (int k = 0; k < 3; ++k)
      EXPECT_EQ(std::bit_cast<float>(u32_at(bytes, 84 + 50 * t + 4 * k)), static_cast<float>(want[k])) << t;
    EXPECT_EQ(bytes[84 + 50 * t + 48], '\0');
    EXPECT_EQ(bytes[84 + 50 * t + 49], '\0');
  }
  EXPECT_EQ(std::bit_cast<float>(u32_at(bytes, 84)), -1.0f);  // first face: x = lo, normal -x
}

TEST(Stl, SharedCornersAreWelded) {
  const Surface s = geom::parse_stl(kQuad, "in.stl", "quad");
  ASSERT_EQ(s.vertices.size(), 4u);
  ASSERT_EQ(s.triangles.size(), 2u);
  EXPECT_EQ(s.triangles[0][0], s.triangles[1][0]);
  EXPECT_EQ(s.triangles[0][2], s.triangles[1][1]);
  EXPECT_EQ(s.vertices[s.triangles[1][2]], Vec3(0, 1, 0));
}

TEST(Stl, ScaleAndOffsetApplyToEveryVertex) {
  const geom::StlTransform tf{1e-3, Vec3(0.5, -2, 7)};
  const Surface raw = geom::parse_stl(kQuad, "in.stl", "quad");
  const Surface s = geom::parse_stl(kQuad, "in.stl", "quad", tf);
  ASSERT_EQ(s.vertices.size(), raw.vertices.size());
  for (std::size_t v = 0; v < s.vertices.size(); ++v) {
    const Vec3 want = tf.scale * raw.vertices[v] + tf.offset;
    EXPECT_EQ(s.vertices[v], want) << v;
  }
}

TEST(Stl, KeywordCaseAndWhitespaceAreFree) {
  const std::string text =
      "  \r\nSOLID Named Part 7\r\n\tFacet   Normal +0 -0 1e0\r\nOUTER loop vertex 0 0 0\r\n"
      "Vertex +1.0 0 0 VERTEX 1 1.5e+0 0 EndLoop\r\n\r\nENDFACET\r\nEndSolid whatever it was";
  const Surface s = geom::parse_stl(text, "in.stl", "p");
  ASSERT_EQ(s.triangles.size(), 1u);
  EXPECT_EQ(s.vertices[s.triangles[0][2]], Vec3(1, 1.5, 0));
}

TEST(Stl, SeveralSolidsGoIntoOneSurface) {
  const Surface s = geom::parse_stl(kQuad + quad_with_line(4, "vertex 0 0 -1"), "in.stl", "two");
  EXPECT_EQ(s.triangles.size(), 4u);
  EXPECT_EQ(s.vertices.size(), 5u);
}

TEST(Stl, BinaryWhoseHeaderSaysSolidIsReadAsBinary) {
  std::string bytes = geom::stl_binary_bytes(geom::box_surface("b", Vec3(0, 0, 0), Vec3(1, 2, 3)));
  const std::string header = "solid box exported by some CAD tool";
  bytes.replace(0, header.size(), header);
  const Surface s = geom::parse_stl(bytes, "in.stl", "box");
  EXPECT_EQ(s.triangles.size(), 12u);
  EXPECT_EQ(s.vertices.size(), 8u);
}

TEST(StlErrors, MissingFileNamesThePathAndTheReason) {
  const std::string path = "/nonexistent-lbmdem-dir/wall.stl";
  try {
    (void)geom::read_stl(path, "wall");
    ADD_FAILURE() << "read a missing file";
  } catch (const geom::GeometryError& e) {
    const std::string msg = e.what();
    EXPECT_EQ(msg.rfind(path + ": ", 0), 0u) << msg;
    EXPECT_NE(msg.find("No such file or directory"), std::string::npos) << msg;
  }
}

TEST(StlErrors, EmptyFile) {
  TempDir dir;
  write_file(dir.file("empty.stl"), "");
  try {
    (void)geom::read_stl(dir.file("empty.stl"), "wall");
    ADD_FAILURE() << "read an empty file";
  } catch (const geom::GeometryError& e) {
    const std::string msg = e.what();
    EXPECT_EQ(msg.rfind(dir.file("empty.stl") + ": ", 0), 0u) << msg;
    EXPECT_NE(msg.find("empty file"), std::string::npos) << msg;
  }
  expect_refused("", {"empty file"});
  expect_refused("not an stl", {"10 bytes", "neither"});
}

TEST(StlErrors, TruncatedBinarySaysWhatTheCountNeeds) {
  const std::string bytes = geom::stl_binary_bytes(geom::box_surface("b", Vec3(0, 0, 0), Vec3(1, 1, 1)));
  expect_refused(bytes.substr(0, bytes.size() - 10),
                 {"binary STL of 674 bytes says it holds 12 triangles, which needs 84 + 50 * 12 = 684 bytes"});
  // Also when the header starts with "solid" (the NUL bytes of the count show it is not text).
  std::string solid = bytes.substr(0, 600);
  solid.replace(0, 6, "solid ");
  expect_refused(solid, {"binary STL of 600 bytes says it holds 12 triangles"});
  // A count near 2^32 is not wrapped around.
  std::string huge(100, '\0');
  huge.replace(80, 4, "\xff\xff\xff\xff");
  expect_refused(huge, {"holds 4294967295 triangles", "= 214748364834 bytes"});
}

TEST(StlErrors, FacetWithTwoOrFourVerticesNamesTheLine) {
  expect_refused(quad_with_line(6, ""), {"line 7:", "facet of line 2 has 2 vertices"});
  expect_refused(quad_with_line(13, "vertex 0 1 0 vertex 0 2 0"), {"line 13:", "4th vertex", "facet of line 9"});
}

TEST(StlErrors, BrokenStructureNamesTheLine) {
  expect_refused(quad_with_line(10, "  outer"), {"line 11:", "expected \"loop\"", "\"vertex\""});
  expect_refused(quad_with_line(15, ""), {"line 16:", "expected \"endfacet\"", "\"endsolid\""});
  expect_refused(quad_with_line(16, ""), {"line 17:", "no \"endsolid\""});
  expect_refused(kQuad + "facet\n", {"line 17:", "after \"endsolid\"", "\"facet\""});
  expect_refused(quad_with_line(5, "vertex 1 0"), {"line 6:", "expected a number", "\"vertex\""});
  expect_refused(quad_with_line(5, "vertex 1 0 0x1"), {"line 5:", "\"0x1\""});
  expect_refused(quad_with_line(5, "vertex 1 0 1,5"), {"line 5:", "\"1,5\""});
}

TEST(StlErrors, NonFiniteNumbersNameTheLine) {
  for (const std::string bad : {"nan", "-inf", "infinity", "1e400", "-1e400"})
    expect_refused(quad_with_line(12, "vertex 1 " + bad + " 0"), {"line 12:", "\"" + bad + "\""});
  expect_refused(quad_with_line(9, "facet normal 0 nan 1"), {"line 9:", "\"nan\""});
  // Binary: a NaN corner names the triangle.
  std::string bytes = geom::stl_binary_bytes(geom::box_surface("b", Vec3(0, 0, 0), Vec3(1, 1, 1)));
  const std::uint32_t nan_bits = std::bit_cast<std::uint32_t>(std::numeric_limits<float>::quiet_NaN());
  std::memcpy(bytes.data() + 84 + 50 * 5 + 12 + 12 + 4, &nan_bits, 4);
  expect_refused(bytes, {"triangle 5: corner 1 is not finite"});
}

TEST(StlErrors, DegenerateTriangleIsNamed) {
  expect_refused(quad_with_line(13, "vertex 2 2 0"), {"triangle 1: degenerate"});
  expect_refused(quad_with_line(5, "vertex 0 0 0"), {"triangle 0: degenerate"});
}

TEST(StlErrors, ScaleThatOverflowsOrTurnsInsideOut) {
  expect_refused(quad_with_line(6, "vertex 10 1 0"), {"triangle 0:", "not finite"}, {1e308, Vec3(0, 0, 0)});
  expect_refused(kQuad, {"scale must be finite and positive"}, {-1.0, Vec3(0, 0, 0)});
  expect_refused(kQuad, {"scale must be finite and positive"}, {0.0, Vec3(0, 0, 0)});
}

TEST(StlErrors, ZeroTriangles) {
  expect_refused("solid nothing\nendsolid nothing\n", {"no facets"});
  expect_refused(std::string(84, '\0'), {"holds no triangles"});
}

TEST(StlErrors, WritingWhereNoDirectoryIsNamesThePath) {
  const std::string path = "/nonexistent-lbmdem-dir/out.stl";
  try {
    geom::write_stl_binary(path, geom::box_surface("b", Vec3(0, 0, 0), Vec3(1, 1, 1)));
    ADD_FAILURE() << "wrote into a missing directory";
  } catch (const geom::GeometryError& e) {
    EXPECT_EQ(std::string(e.what()).rfind(path + ": ", 0), 0u) << e.what();
  }
  Surface big = geom::box_surface("big", Vec3(0, 0, 0), Vec3(1e39, 1, 1));
  EXPECT_THROW((void)geom::stl_binary_bytes(big), geom::GeometryError);
}

}  // namespace
