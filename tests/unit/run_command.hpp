// A shell command's output and status, for the tests that run the coordinator binary.
#pragma once

#include <array>
#include <cstdio>
#include <string>
#include <utility>

namespace test_helpers {

// Runs `cmd` through the shell with stderr joined to stdout: its output and pclose's status.
inline std::pair<std::string, int> run_command(const std::string& cmd) {
  FILE* pipe = popen((cmd + " 2>&1").c_str(), "r");
  if (!pipe) return {"popen failed", -1};
  std::string output;
  std::array<char, 4096> buf;
  while (std::size_t k = fread(buf.data(), 1, buf.size(), pipe)) output.append(buf.data(), k);
  return {output, pclose(pipe)};
}

}  // namespace test_helpers
