// Small helpers the scene tests share: a scene's refusal text and a one-place text edit.
#pragma once

#include <gtest/gtest.h>

#include <string>

#include "scene.hpp"

namespace test_helpers {

// Two particles in a closed box, linear contacts (line numbers: the particles are on lines 6, 7).
inline constexpr const char* kDem = R"(domain { size { x: 1e-3 y: 1e-3 z: 1e-3 } }
gravity { z: -9.81 }
time { steps: 10 dt: 1e-4 }
particles {
  normal_stiffness: 10
  particle { radius: 1e-4 density: 2500 position { x: 5e-4 y: 5e-4 z: 5e-4 } }
  particle { radius: 1e-4 density: 2500 position { x: 2e-4 y: 5e-4 z: 5e-4 } }
}
)";

// What parse_scene says of `text` (labelled s.pbtxt), or "accepted".
inline std::string refusal(const std::string& text) {
  try {
    coord::parse_scene(text, "s.pbtxt");
  } catch (const coord::InputError& e) {
    return e.what();
  }
  return "accepted";
}

// `s` with its first `from` replaced by `to` (a test failure when there is none).
inline std::string replace(std::string s, const std::string& from, const std::string& to) {
  const auto at = s.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  if (at != std::string::npos) s.replace(at, from.size(), to);
  return s;
}

}  // namespace test_helpers
