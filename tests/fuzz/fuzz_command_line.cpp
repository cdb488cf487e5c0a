// libFuzzer target: the coordinator's command line (coordinator/command_line.cpp). The input is
// split at NUL bytes into at most 32 arguments after the program name.
// Contract under test: any argument list gives a Command (help and errors as exit codes 0 and 2,
// never anything else); nothing is run or read. Crashes, sanitizer reports and escaping
// exceptions are findings.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <sstream>
#include <string>
#include <vector>

#include "command_line.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  std::vector<std::string> args = {"coordinator"};
  std::string current;
  for (std::size_t i = 0; i < size && args.size() < 33; ++i) {
    if (data[i] == 0) {
      args.push_back(current);
      current.clear();
    } else {
      current.push_back(static_cast<char>(data[i]));
    }
  }
  if (args.size() < 33) args.push_back(current);
  std::vector<const char*> argv;
  for (const auto& a : args) argv.push_back(a.c_str());
  std::ostringstream out, err;
  const coord::Command cmd = coord::parse_command_line(int(argv.size()), argv.data(), out, err);
  if (cmd.verb == coord::Command::Verb::kExit && cmd.exit_code != 0 && cmd.exit_code != 2) std::abort();
  return 0;
}
