#include "geometry/stl.hpp"

#include <sys/stat.h>

#include <Eigen/Geometry>

#include <array>
#include <bit>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <sstream>
#include <system_error>
#include <vector>

namespace geom {

namespace {

using Soup = std::vector<std::array<Vec3, 3>>;

constexpr std::size_t kHeaderBytes = 80;
constexpr std::size_t kBinaryPrefix = 84;  // header + uint32 count
constexpr std::size_t kFacetBytes = 50;    // 12 floats + uint16 attribute

[[noreturn]] void fail(const std::string& source, const std::string& what) {
  throw GeometryError(source + ": " + what);
}

std::uint32_t read_u32(std::string_view bytes, std::size_t at) {
  std::uint32_t v = 0;
  for (int k = 3; k >= 0; --k) v = (v << 8) | static_cast<unsigned char>(bytes[at + k]);
  return v;
}

void append_u32(std::string& out, std::uint32_t v) {
  for (int k = 0; k < 4; ++k) out.push_back(static_cast<char>((v >> (8 * k)) & 0xff));
}

std::string vec_text(const Vec3& v) {
  std::ostringstream out;
  out.precision(9);
  out << "(" << v.x() << ", " << v.y() << ", " << v.z() << ")";
  return out.str();
}

// ---- binary -----------------------------------------------------------------------------------

Soup binary_soup(std::string_view bytes, const std::string& source, std::uint32_t count) {
  Soup soup;
  soup.reserve(count);  // the size check has made sure the bytes are there
  for (std::size_t t = 0; t < count; ++t) {
    const std::size_t base = kBinaryPrefix + kFacetBytes * t + 12;  // past the facet normal
    std::array<Vec3, 3> corners;
    for (int k = 0; k < 3; ++k) {
      for (int a = 0; a < 3; ++a)
        corners[k][a] = std::bit_cast<float>(read_u32(bytes, base + 12 * std::size_t(k) + 4 * std::size_t(a)));
      if (!corners[k].allFinite())
        fail(source, "triangle " + std::to_string(t) + ": corner " + std::to_string(k) + " is not finite " +
                         vec_text(corners[k]));
    }
    soup.push_back(corners);
  }
  return soup;
}

// ---- ASCII ------------------------------------------------------------------------------------

struct Token {
  std::string_view text;  // empty at the end of the input
  std::size_t line = 0;   // 1-based
};

bool is_space(char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\v' || c == '\f'; }

bool keyword_is(std::string_view tok, std::string_view keyword) {
  if (tok.size() != keyword.size()) return false;
  for (std::size_t i = 0; i < tok.size(); ++i) {
    char c = tok[i];
    if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
    if (c != keyword[i]) return false;
  }
  return true;
}

// A token for a message: at most 40 characters, anything unprintable as '?'.
std::string shown(std::string_view tok) {
  if (tok.empty()) return "the end of the file";
  std::string out = "\"";
  for (std::size_t i = 0; i < tok.size() && i < 40; ++i) out.push_back(tok[i] >= 0x20 && tok[i] < 0x7f ? tok[i] : '?');
  if (tok.size() > 40) out += "...";
  return out + "\"";
}

class Lexer {
 public:
  Lexer(std::string_view text, const std::string& source) : text_(text), source_(source) {}

  Token next() {
    while (pos_ < text_.size() && is_space(text_[pos_])) {
      if (text_[pos_] == '\n') ++line_;
      ++pos_;
    }
    const std::size_t start = pos_;
    while (pos_ < text_.size() && !is_space(text_[pos_])) ++pos_;
    return {text_.substr(start, pos_ - start), line_};
  }

  // Skips what is left of the current line (a solid's name).
  void skip_line() {
    while (pos_ < text_.size() && text_[pos_] != '\n') ++pos_;
  }

  std::size_t line() const { return line_; }

  [[noreturn]] void fail_at(std::size_t line, const std::string& what) const {
    fail(source_, "line " + std::to_string(line) + ": " + what);
  }

  void expect(std::string_view keyword, std::string_view context) {
    const Token t = next();
    if (!keyword_is(t.text, keyword))
      fail_at(t.line, "expected \"" + std::string(keyword) + "\" " + std::string(context) + ", found " + shown(t.text));
  }

  double number(std::string_view what) {
    const Token t = next();
    std::string_view s = t.text;
    if (s.size() > 1 && s[0] == '+' && s[1] != '-' && s[1] != '+') s.remove_prefix(1);
    double v = 0;
    const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
    if (s.empty() || ec == std::errc::invalid_argument || end != s.data() + s.size())
      fail_at(t.line, "expected a number (" + std::string(what) + "), found " + shown(t.text));
    if (ec == std::errc::result_out_of_range) fail_at(t.line, shown(t.text) + " is out of the range of a double");
    if (!std::isfinite(v)) fail_at(t.line, shown(t.text) + " is not a finite number");
    return v;
  }

  Vec3 triple(std::string_view what) {
    Vec3 v;
    for (int a = 0; a < 3; ++a) v[a] = number(what);
    return v;
  }

 private:
  std::string_view text_;
  const std::string& source_;
  std::size_t pos_ = 0;
  std::size_t line_ = 1;
};

// One facet, its "facet" keyword already read (on line `facet_line`).
std::array<Vec3, 3> ascii_facet(Lexer& lex, std::size_t facet_line) {
  lex.expect("normal", "after \"facet\"");
  (void)lex.triple("the facet normal");  // ignored: the winding decides
  lex.expect("outer", "after the facet normal");
  lex.expect("loop", "after \"outer\"");
  std::array<Vec3, 3> corners;
  int n = 0;
  for (;;) {
    const Token t = lex.next();
    if (keyword_is(t.text, "vertex")) {
      if (n == 3)
        lex.fail_at(t.line,
                    "a 4th vertex in the facet of line " + std::to_string(facet_line) + "; a facet has exactly 3");
      corners[n++] = lex.triple("a vertex coordinate");
    } else if (keyword_is(t.text, "endloop")) {
      if (n != 3)
        lex.fail_at(t.line, "the facet of line " + std::to_string(facet_line) + " has " + std::to_string(n) +
                                (n == 1 ? " vertex" : " vertices") + "; a facet has exactly 3");
      break;
    } else {
      lex.fail_at(t.line, "expected \"vertex\" or \"endloop\", found " + shown(t.text));
    }
  }
  lex.expect("endfacet", "after \"endloop\"");
  return corners;
}

// The facets of every solid ... endsolid block; the bytes start (after blanks) with "solid".
Soup ascii_soup(std::string_view text, const std::string& source) {
  Lexer lex(text, source);
  Soup soup;
  Token t = lex.next();  // "solid": checked by the caller
  for (;;) {
    lex.skip_line();  // the solid's name
    for (t = lex.next(); !keyword_is(t.text, "endsolid"); t = lex.next()) {
      if (t.text.empty()) lex.fail_at(t.line, "the file ends inside a solid (no \"endsolid\")");
      if (!keyword_is(t.text, "facet"))
        lex.fail_at(t.line, "expected \"facet\" or \"endsolid\", found " + shown(t.text));
      if (soup.size() == kMaxStlTriangles)
        lex.fail_at(t.line, "more than " + std::to_string(kMaxStlTriangles) + " facets, the most this reader accepts");
      soup.push_back(ascii_facet(lex, t.line));
    }
    lex.skip_line();  // the name after endsolid
    t = lex.next();
    if (t.text.empty()) return soup;
    if (!keyword_is(t.text, "solid"))
      lex.fail_at(t.line, "expected \"solid\" or the end of the file after \"endsolid\", found " + shown(t.text));
  }
}

bool starts_with_solid(std::string_view bytes) {
  std::size_t i = 0;
  while (i < bytes.size() && is_space(bytes[i])) ++i;
  std::size_t j = i;
  while (j < bytes.size() && !is_space(bytes[j])) ++j;
  return keyword_is(bytes.substr(i, j - i), "solid");
}

// The triangle soup of either format, or a GeometryError.
Soup any_soup(std::string_view bytes, const std::string& source) {
  const std::uint64_t size = bytes.size();
  if (size >= kBinaryPrefix) {
    const std::uint32_t count = read_u32(bytes, kHeaderBytes);
    const std::uint64_t needed = kBinaryPrefix + kFacetBytes * std::uint64_t(count);
    if (needed == size) {
      if (count == 0) fail(source, "binary STL that holds no triangles");
      if (count > kMaxStlTriangles)
        fail(source, "binary STL of " + std::to_string(count) + " triangles, more than the " +
                         std::to_string(kMaxStlTriangles) + " this reader accepts");
      return binary_soup(bytes, source, count);
    }
  }
  if (starts_with_solid(bytes) && bytes.find('\0') == std::string_view::npos) {
    Soup soup = ascii_soup(bytes, source);
    if (soup.empty()) fail(source, "ASCII STL that holds no facets");
    return soup;
  }
  if (size == 0) fail(source, "empty file (0 bytes), not an STL file");
  if (size < kBinaryPrefix)
    fail(source, std::to_string(size) +
                     " bytes, neither an ASCII STL (which starts with \"solid\") nor a binary STL (" +
                     std::to_string(kBinaryPrefix) + " bytes at least)");
  const std::uint32_t count = read_u32(bytes, kHeaderBytes);
  fail(source, "binary STL of " + std::to_string(size) + " bytes says it holds " + std::to_string(count) +
                   " triangles, which needs 84 + 50 * " + std::to_string(count) + " = " +
                   std::to_string(kBinaryPrefix + kFacetBytes * std::uint64_t(count)) +
                   " bytes (truncated or not an STL file)");
}

std::string os_reason(int err) { return std::generic_category().message(err); }

}  // namespace

Surface parse_stl(std::string_view bytes, const std::string& source, const std::string& name,
                  const StlTransform& transform) {
  if (!(transform.scale > 0) || !std::isfinite(transform.scale)) {
    std::ostringstream out;
    out << "the scale must be finite and positive (it is " << transform.scale << ")";
    fail(source, out.str());
  }
  Surface s = weld(name, any_soup(bytes, source));
  for (Vec3& v : s.vertices) v = transform.scale * v + transform.offset;
  if (const auto problem = surface_problem(s)) fail(source, *problem);
  return s;
}

Surface read_stl(const std::string& path, const std::string& name, const StlTransform& transform) {
  // A regular file of bounded size: a directory, a device (/dev/zero never ends) or a file of
  // more than kLargestStlFile bytes is refused before it is read.
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) fail(path, "cannot open: " + os_reason(errno));
  if (!S_ISREG(st.st_mode)) fail(path, "is not a regular file (a directory or a device): give an STL file");
  if (st.st_size > kLargestStlFile)
    fail(path, "is " + std::to_string(st.st_size) + " bytes, more than the " + std::to_string(kLargestStlFile >> 20) +
                   " MiB an STL file may have here");
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) fail(path, "cannot open: " + os_reason(errno));
  std::string bytes;
  std::array<char, 1 << 16> chunk;
  for (;;) {
    const std::size_t got = std::fread(chunk.data(), 1, chunk.size(), f);
    bytes.append(chunk.data(), got);
    if (got < chunk.size() || bytes.size() > std::size_t(kLargestStlFile)) break;
  }
  const int err = errno;
  const bool bad = std::ferror(f) != 0;
  std::fclose(f);
  if (bad) fail(path, "cannot read: " + os_reason(err));
  return parse_stl(bytes, path, name, transform);
}

std::string stl_binary_bytes(const Surface& s) {
  if (s.triangles.size() > std::numeric_limits<std::uint32_t>::max())
    fail(s.name, std::to_string(s.triangles.size()) + " triangles, more than a binary STL can count");
  constexpr double float_max = std::numeric_limits<float>::max();
  for (std::size_t v = 0; v < s.vertices.size(); ++v)
    if (!s.vertices[v].allFinite() || s.vertices[v].cwiseAbs().maxCoeff() > float_max)
      fail(s.name, "vertex " + std::to_string(v) + " " + vec_text(s.vertices[v]) +
                       " is not finite in a binary STL's 32-bit floats");
  std::string out;
  out.reserve(kBinaryPrefix + kFacetBytes * s.triangles.size());
  std::string header = "binary STL written by lbmdem: " + s.name;
  header.resize(kHeaderBytes, ' ');
  out += header;
  append_u32(out, static_cast<std::uint32_t>(s.triangles.size()));
  for (std::size_t t = 0; t < s.triangles.size(); ++t) {
    const Triangle& tri = s.triangles[t];
    for (const std::uint32_t v : tri)
      if (v >= s.vertices.size())
        fail(s.name, "triangle " + std::to_string(t) + ": vertex index " + std::to_string(v) + " beyond the " +
                         std::to_string(s.vertices.size()) + " vertices");
    const Vec3 &a = s.vertices[tri[0]], &b = s.vertices[tri[1]], &c = s.vertices[tri[2]];
    Vec3 n = (b - a).cross(c - a);
    const double len = n.norm();
    n = len > 0 && std::isfinite(len) ? Vec3(n / len) : Vec3::Zero();
    const std::array<const Vec3*, 4> rows{&n, &a, &b, &c};
    for (const Vec3* p : rows)
      for (int k = 0; k < 3; ++k) append_u32(out, std::bit_cast<std::uint32_t>(static_cast<float>((*p)[k])));
    out.push_back('\0');  // attribute byte count: 0
    out.push_back('\0');
  }
  return out;
}

void write_stl_binary(const std::string& path, const Surface& s) {
  const std::string bytes = stl_binary_bytes(s);
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) fail(path, "cannot open for writing: " + os_reason(errno));
  const bool wrote = std::fwrite(bytes.data(), 1, bytes.size(), f) == bytes.size();
  int err = errno;
  const bool closed = std::fclose(f) == 0;
  if (wrote && !closed) err = errno;
  if (!wrote || !closed) fail(path, "cannot write: " + os_reason(err));
}

}  // namespace geom
