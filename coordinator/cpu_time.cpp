#include "cpu_time.hpp"

#include <time.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <string>

namespace coord {

double calling_thread_cpu_seconds() {
  timespec ts{};
  if (clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts) != 0) return 0;
  return double(ts.tv_sec) + 1e-9 * double(ts.tv_nsec);
}

namespace {

// Parent of process `pid` from /proc/PID/stat ("pid (comm) state ppid ..."; comm may hold
// spaces and parentheses, so the fields after it are found from the last ')'); -1 if unreadable.
pid_t parent_of(const std::string& pid) {
  std::ifstream in("/proc/" + pid + "/stat");
  std::string line;
  if (!std::getline(in, line)) return -1;
  const auto close = line.rfind(')');
  if (close == std::string::npos || close + 4 > line.size()) return -1;
  std::size_t pos = close + 2;                   // the state field
  pos = line.find(' ', pos);                     // before ppid
  if (pos == std::string::npos) return -1;
  return static_cast<pid_t>(std::stol(line.substr(pos + 1)));
}

bool all_digits(const std::string& s) {
  if (s.empty()) return false;
  for (char c : s)
    if (c < '0' || c > '9') return false;
  return true;
}

// On-CPU seconds of process `pid`'s ZeroMQ background threads.
double zmq_threads_seconds(pid_t pid) {
  double seconds = 0;
  std::error_code ec;
  const std::filesystem::path tasks = "/proc/" + std::to_string(pid) + "/task";
  for (const auto& task : std::filesystem::directory_iterator(tasks, ec)) {
    std::ifstream comm(task.path() / "comm");
    std::string name;
    if (!std::getline(comm, name) || name.rfind("ZMQbg/", 0) != 0) continue;
    std::ifstream sched(task.path() / "schedstat");  // on-CPU ns, wait ns, time slices
    long long on_cpu_ns = 0;
    if (sched >> on_cpu_ns) seconds += 1e-9 * double(on_cpu_ns);
  }
  return seconds;
}

}  // namespace

std::vector<pid_t> process_trees(const std::vector<pid_t>& roots) {
  std::set<pid_t> run{getpid()};
  if (!roots.empty()) {
    std::map<pid_t, std::vector<pid_t>> children;
    std::error_code ec;
    for (const auto& entry : std::filesystem::directory_iterator("/proc", ec)) {
      const std::string name = entry.path().filename().string();
      if (!all_digits(name)) continue;
      const pid_t parent = parent_of(name);
      if (parent > 0) children[parent].push_back(static_cast<pid_t>(std::stol(name)));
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
}

double messaging_cpu_seconds(const std::vector<pid_t>& processes) {
  double seconds = 0;
  for (pid_t p : processes) seconds += zmq_threads_seconds(p);
  return seconds;
}

}  // namespace coord
