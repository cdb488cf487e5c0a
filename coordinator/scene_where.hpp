// What the scene's section files share: the locator that names file, line and field in an
// error, and the small checks built on it. Internal to the scene reader (scene*.cpp).
#pragma once

#include <google/protobuf/text_format.h>

#include <algorithm>
#include <array>
#include <cfloat>
#include <cmath>
#include <iomanip>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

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

// Derived values out of the range of double. A derived value is a product of powers of inputs
// (dt = (tau - 1/2) dx^2 / (3 nu), the force scale rho0 dx^4 / dt^2, ...); when it overflows or
// underflows, the input to blame is the one whose factors pushed it furthest that way: the
// largest (overflow) or smallest (underflow) sum of power x log10 |value| over its factors (dx
// enters the force scale as dx^4 and through dt^-2 as dx^-4: not at all, with tau given).
struct Factor {
  Where where;        // the input's section
  const char* field;  // the input's field there
  double value;       // its value as given
  double power;       // the power of what enters the derived value
  double enters = 0;  // what enters, when not the value itself (tau: (tau - 1/2) / 3); 0: the value
};

// The factors of a derived value that enters another as value^power.
inline std::vector<Factor> raised(std::vector<Factor> factors, double power) {
  for (Factor& f : factors) f.power *= power;
  return factors;
}

inline std::vector<Factor> joined(std::vector<Factor> a, const std::vector<Factor>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

// Refuses `value`, the derived quantity `what` ("dt = (tau - 1/2) dx^2 / (3 nu)"), unless it is
// finite and, where `nonzero` (the inputs say it is not zero), at least the smallest normal double
// (an underflow to 0 silently drops the quantity; subnormal numbers are also 100x slower in
// arithmetic). Names the input to blame, with what to do.
inline void require_in_range(double value, const std::vector<Factor>& factors, const std::string& what,
                             const std::string& unit, bool nonzero = true) {
  const bool too_large = !std::isfinite(value);
  const bool too_small = nonzero && !too_large && std::abs(value) < DBL_MIN;
  if ((!too_large && !too_small) || factors.empty()) return;
  std::vector<std::pair<const Factor*, double>> inputs;  // each input once, with its share
  for (const Factor& f : factors) {
    const double v = std::abs(f.enters != 0 ? f.enters : f.value);
    const double share = v > 0 ? f.power * std::log10(v) : 0.0;
    auto same = std::find_if(inputs.begin(), inputs.end(), [&](const auto& in) {
      return in.first->where.name(in.first->field) == f.where.name(f.field);
    });
    if (same == inputs.end())
      inputs.emplace_back(&f, share);
    else
      same->second += share;
  }
  auto blame = inputs.begin();
  for (auto in = inputs.begin(); in != inputs.end(); ++in)
    if (too_large ? in->second > blame->second : in->second < blame->second) blame = in;
  const Factor& f = *blame->first;
  f.where.fail(f.field, num(f.value) + " makes " + what + " = " + num(value) + unit +
                            (too_large ? ", beyond the largest double (1.8e308)"
                                       : ", below the smallest normal double (2.2e-308)") +
                            "; the scene's numbers are too far apart for double precision: check their units (SI: "
                            "m, s, kg/m^3, Pa/m)");
}

inline constexpr double kCs = 0.57735026918962576;  // lattice speed of sound 1/sqrt(3)
inline constexpr const char* kAxis[3] = {"x", "y", "z"};

}  // namespace coord
