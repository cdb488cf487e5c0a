#include "cpu_time.hpp"

#include <time.h>
#include <unistd.h>

#include <charconv>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <set>
#include <string>

namespace coord {

double calling_thread_cpu_seconds() noexcept {
  timespec ts{};
  if (clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts) != 0) return 0;
  return double(ts.tv_sec) + 1e-9 * double(ts.tv_nsec);
}

namespace {

// The leading decimal number of `text` from `pos` on (spaces skipped); false if there is none.
template <class Int>
bool parse_number(const std::string& text, std::size_t pos, Int& value) {
  while (pos < text.size() && text[pos] == ' ') ++pos;
  if (pos >= text.size()) return false;
  const auto [end, ec] = std::from_chars(text.data() + pos, text.data() + text.size(), value);
  return ec == std::errc{} && end != text.data() + pos;
}

std::string read_all(const std::filesystem::path& path) {
  std::ifstream in(path);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// Parent of process `pid` from /proc/PID/stat ("pid (comm) state ppid ..."; comm may hold any
// character, so the fields after it are found from the last ')'); -1 if unreadable.
pid_t parent_of(const std::string& pid) {
  const std::string stat = read_all("/proc/" + pid + "/stat");
  const auto close = stat.rfind(')');
  if (close == std::string::npos) return -1;
  const auto state_end = stat.find(' ', close + 2);  // ") S ppid": the space after the state
  long parent = -1;
  if (state_end == std::string::npos || !parse_number(stat, state_end, parent)) return -1;
  return static_cast<pid_t>(parent);
}

// On-CPU seconds of process `pid`'s ZeroMQ background threads (0 for a process that is gone).
double zmq_threads_seconds(pid_t pid) {
  double seconds = 0;
  std::error_code ec;
  std::filesystem::directory_iterator it("/proc/" + std::to_string(pid) + "/task", ec), end;
  for (; !ec && it != end; it.increment(ec)) {
    std::string name = read_all(it->path() / "comm");
    if (name.rfind("ZMQbg/", 0) != 0) continue;
    long long on_cpu_ns = 0;  // schedstat: on-CPU ns, wait ns, time slices
    if (parse_number(read_all(it->path() / "schedstat"), 0, on_cpu_ns)) seconds += 1e-9 * double(on_cpu_ns);
  }
  return seconds;
}

}  // namespace

std::vector<pid_t> process_trees(const std::vector<pid_t>& roots) noexcept {
  try {
    std::set<pid_t> run{getpid()};
    if (!roots.empty()) {
      std::map<pid_t, std::vector<pid_t>> children;
      std::error_code ec;
      std::filesystem::directory_iterator it("/proc", ec), end;
      for (; !ec && it != end; it.increment(ec)) {
        const std::string name = it->path().filename().string();
        long pid = 0;
        if (name.find_first_not_of("0123456789") != std::string::npos || !parse_number(name, 0, pid)) continue;
        const pid_t parent = parent_of(name);
        if (parent > 0) children[parent].push_back(static_cast<pid_t>(pid));
      }
      std::vector<pid_t> todo(roots.begin(), roots.end());
      while (!todo.empty()) {
        const pid_t p = todo.back();
        todo.pop_back();
        if (p <= 0 || !run.insert(p).second) continue;
        for (pid_t c : children[p]) todo.push_back(c);
      }
    }
    return {run.begin(), run.end()};
  } catch (...) {  // out of memory: count this process only
    return {getpid()};
  }
}

double messaging_cpu_seconds(const std::vector<pid_t>& processes) noexcept {
  double seconds = 0;
  for (pid_t p : processes) {
    try {
      seconds += zmq_threads_seconds(p);
    } catch (...) {  // unreadable (a process that ended, out of memory): not counted
    }
  }
  return seconds;
}

}  // namespace coord
