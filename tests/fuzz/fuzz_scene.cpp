// libFuzzer target: the scene parser and validator (coordinator/scene.cpp).
// Contract under test: any text either resolves to a scene or throws coord::InputError. Any other
// exception escapes and aborts (a finding), as do crashes, sanitizer reports, hangs and
// unbounded allocations. A scene that resolves is also printed as `coordinator check` would.
#include <cstddef>
#include <cstdint>
#include <sstream>
#include <string>

#include <google/protobuf/io/tokenizer.h>
#include <google/protobuf/text_format.h>

#include <cmath>

#include "scene.hpp"

namespace {

// Work limit (README "Work limits"): a fill places as many particles as it asks for, and a
// valid scene may ask for millions; scenes whose fills would place more than 1000 are skipped.
class Quiet : public google::protobuf::io::ErrorCollector {
 public:
  void AddError(int, google::protobuf::io::ColumnNumber, const std::string&) override {}
};

bool fills_too_much(const std::string& text) {
  lbmdem::scene::Scene s;
  google::protobuf::TextFormat::Parser parser;
  Quiet quiet;
  parser.RecordErrorsTo(&quiet);
  if (!parser.ParseFromString(text, &s)) return false;  // parse_scene refuses it
  const auto& d = s.domain().size();
  double particles = 0;
  for (const auto& f : s.particles().fill()) {
    if (f.has_count()) {
      particles += double(f.count());
      continue;
    }
    const double r = f.has_uniform_radius() ? f.uniform_radius().min()
                     : f.has_lognormal_radius() ? f.lognormal_radius().min()
                                                : f.radius();
    if (!(r > 0)) continue;  // refused by parse_scene before any placement
    particles += std::abs(f.volume_fraction() * d.x() * d.y() * d.z()) / (4.18879 * r * r * r);
  }
  return !(particles <= 1000);  // NaN too
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  if (fills_too_much(text)) return 0;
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
