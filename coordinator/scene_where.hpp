// What the scene's section files share: the locator that names file, line and field in an
// error, and the small checks built on it. Internal to the scene reader (scene*.cpp).
#pragma once

#include <google/protobuf/text_format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <iomanip>
#include <sstream>
#include <string>

#include "scene.hpp"

namespace coord {

// Where a message sits in the scene file, for errors naming file, line and field.
class Where {
 public:
  Where(const std::string* file, const google::protobuf::TextFormat::ParseInfoTree* tree,
        const google::protobuf::Descriptor* desc, std::string path, int line)
      : file_(file), tree_(tree), desc_(desc), path_(std::move(path)), line_(line) {}

  Where child(const char* field, int index = -1) const {
    const google::protobuf::FieldDescriptor* fd = desc_->FindFieldByName(field);
    const google::protobuf::TextFormat::ParseInfoTree* sub = nullptr;
    int line = line_;
    if (tree_ && fd) {
      const int at = slot(fd, index);
      sub = tree_->GetTreeForNested(fd, at);
      const auto loc = tree_->GetLocation(fd, at);
      if (loc.line >= 0) line = loc.line + 1;
    }
    std::string p = path_.empty() ? field : path_ + "." + field;
    if (index >= 0) {  // appended piecewise: GCC 12 warns falsely (-Wrestrict) on "[" + std::string
      p += '[';
      p += std::to_string(index);
      p += ']';
    }
    return Where(file_, sub, fd ? fd->message_type() : nullptr, p, line);
  }

  int line_of(const char* field, int index = -1) const {
    if (!tree_ || !desc_) return line_;
    const google::protobuf::FieldDescriptor* fd = desc_->FindFieldByName(field);
    if (!fd) return line_;
    const auto loc = tree_->GetLocation(fd, slot(fd, index));
    return loc.line >= 0 ? loc.line + 1 : line_;
  }

  std::string name(const char* field) const { return path_.empty() ? field : path_ + "." + field; }

  [[noreturn]] void fail(const char* field, const std::string& what, int index = -1) const {
    throw InputError(*file_ + ":" + std::to_string(line_of(field, index)) + ": " + name(field) + ": " + what);
  }
  [[noreturn]] void fail_here(const std::string& what) const {
    throw InputError(*file_ + ":" + std::to_string(line_) + ": " + path_ + ": " + what);
  }
  int line() const { return line_; }

 private:
  // The parse tree wants index -1 for singular fields and >= 0 for repeated ones (it aborts
  // otherwise); a repeated field named without an index points at its first entry.
  static int slot(const google::protobuf::FieldDescriptor* fd, int index) {
    return fd->is_repeated() ? std::max(index, 0) : -1;
  }

  const std::string* file_;
  const google::protobuf::TextFormat::ParseInfoTree* tree_;
  const google::protobuf::Descriptor* desc_;
  std::string path_;
  int line_;
};

// A number as the scene's messages print it (6 significant digits).
inline std::string num(double v) {
  std::ostringstream s;
  s << std::setprecision(6) << v;
  return s.str();
}

inline void require_positive(const Where& w, const char* field, bool present, double v, const char* unit) {
  if (!present) w.fail(field, std::string("missing (required), in ") + unit);
  if (!std::isfinite(v) || v <= 0) w.fail(field, "must be > 0 " + std::string(unit) + ", got " + num(v));
}

inline std::array<double, 3> arr(const lbmdem::scene::Vec3& v) { return {v.x(), v.y(), v.z()}; }

inline void require_finite(const Where& w, const char* field, const lbmdem::scene::Vec3& v) {
  for (double c : {v.x(), v.y(), v.z()})
    if (!std::isfinite(c)) w.fail(field, "must be finite");
}

inline constexpr double kCs = 0.57735026918962576;  // lattice speed of sound 1/sqrt(3)
inline constexpr const char* kAxis[3] = {"x", "y", "z"};

}  // namespace coord
