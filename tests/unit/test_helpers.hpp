// Small helpers the scene tests share: a scene's refusal text and a one-place text edit.
#pragma once

#include <gtest/gtest.h>

#include <string>

#include "scene.hpp"

namespace test_helpers {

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
