#include "launch.hpp"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>

#include <fcntl.h>
#include <sched.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/stat.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <stdexcept>

namespace coord {

namespace {

std::string describe(int status) {
  if (WIFEXITED(status)) return "exited with code " + std::to_string(WEXITSTATUS(status));
  if (WIFSIGNALED(status))
    return std::string("killed by signal ") + std::to_string(WTERMSIG(status)) + " (" + strsignal(WTERMSIG(status)) +
           ")";
  return "ended (status " + std::to_string(status) + ")";
}

pid_t fork_exec(const std::vector<std::string>& argv, std::uint64_t slice_ns) {
  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  const pid_t parent = getpid();
  const pid_t pid = fork();
  if (pid < 0) throw std::runtime_error(std::string("fork failed: ") + std::strerror(errno));
  if (pid == 0) {
    // Child: end with the parent, however it dies. Its own process group keeps a terminal's
    // Ctrl-C away from it: the coordinator decides how the servers end.
    prctl(PR_SET_PDEATHSIG, SIGTERM);
    setpgid(0, 0);
    if (getppid() != parent) _exit(127);
    // Restore default signal dispositions and mask the coordinator may have changed.
    // OpenMP threads that spin while idle would take the cores from the other servers between
    // their turns in the coupling step (measured: 2.7x slower coupled steps); let them sleep
    // unless the user chose otherwise.
    setenv("OMP_WAIT_POLICY", "PASSIVE", 0);
    set_time_slice(slice_ns);  // the coordinator's own short slice is not the fluid server's
    signal(SIGINT, SIG_DFL);
    signal(SIGTERM, SIG_DFL);
    signal(SIGPIPE, SIG_DFL);
    sigset_t none;
    sigemptyset(&none);
    sigprocmask(SIG_SETMASK, &none, nullptr);
    // Every CPU: with OMP_PROC_BIND set, libgomp pins the coordinator's initial thread to one
    // core when it loads, and a child inherits that mask (measured: a 2-thread fluid server at
    // 1-thread speed). The kernel keeps the mask within the cgroup's cpuset.
    cpu_set_t all;
    CPU_ZERO(&all);
    for (int c = 0; c < CPU_SETSIZE; ++c) CPU_SET(c, &all);
    sched_setaffinity(0, sizeof all, &all);
    execvp(args[0], args.data());
    const std::string msg = std::string("cannot start ") + argv[0] + ": " + std::strerror(errno) + "\n";
    (void)!write(2, msg.data(), msg.size());
    _exit(127);
  }
  return pid;
}

}  // namespace

std::unique_ptr<ChildProcess> ChildProcess::spawn(const std::string& name, const std::vector<std::string>& argv,
                                                  std::uint64_t slice_ns) {
  return std::unique_ptr<ChildProcess>(new ChildProcess(name, fork_exec(argv, slice_ns)));
}

std::unique_ptr<ChildProcess> ChildProcess::shell(const std::string& name, const std::string& command,
                                                  std::uint64_t slice_ns) {
  // exec replaces the shell, so the pid is the server's own when the command is a single program.
  return std::unique_ptr<ChildProcess>(
      new ChildProcess(name, fork_exec({"/bin/sh", "-c", "exec " + command}, slice_ns)));
}

bool set_time_slice(std::uint64_t ns) {
  if (ns > 0) {
    const char* off = std::getenv("LBMDEM_SHORT_SLICE");  // no allocation: also runs between fork and exec
    if (off && std::strcmp(off, "0") == 0) return false;
  }
  // struct sched_attr (include/uapi/linux/sched/types.h); for the fair policies sched_runtime is
  // the slice (0: the default). glibc has no wrapper.
  struct Attr {
    std::uint32_t size, sched_policy;
    std::uint64_t sched_flags;
    std::int32_t sched_nice;
    std::uint32_t sched_priority;
    std::uint64_t sched_runtime, sched_deadline, sched_period;
    std::uint32_t sched_util_min, sched_util_max;
  };
  static_assert(sizeof(Attr) == 56, "struct sched_attr, version 1");
  constexpr std::uint64_t kResetOnFork = 0x01;  // SCHED_FLAG_RESET_ON_FORK
  Attr attr{};
  if (syscall(SYS_sched_getattr, 0, &attr, static_cast<unsigned>(sizeof attr), 0u) != 0) return false;
  // Only the fair policies have slices; a real-time or idle thread keeps what it has.
  if (attr.sched_policy != SCHED_OTHER && attr.sched_policy != SCHED_BATCH) return false;
  Attr want{};
  want.size = sizeof want;
  want.sched_policy = attr.sched_policy;
  want.sched_flags = attr.sched_flags & kResetOnFork;
  want.sched_nice = attr.sched_nice;
  want.sched_runtime = ns;
  if (syscall(SYS_sched_setattr, 0, &want, 0u) != 0) return false;
  if (ns == 0) return true;
  // Before Linux 6.12 a fair thread's sched_runtime is accepted and ignored: it reads back as 0.
  Attr got{};
  return syscall(SYS_sched_getattr, 0, &got, static_cast<unsigned>(sizeof got), 0u) == 0 && got.sched_runtime == ns;
}

ChildProcess::~ChildProcess() { terminate(); }

std::string ChildProcess::ended() {
  if (reaped_) return describe(status_);
  int status = 0;
  const pid_t r = waitpid(pid_, &status, WNOHANG);
  if (r == pid_) {
    reaped_ = true;
    status_ = status;
    return describe(status);
  }
  return {};
}

bool ChildProcess::wait_exit(std::chrono::milliseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (ended().empty()) {
    if (std::chrono::steady_clock::now() > deadline) return false;
    usleep(5000);
  }
  return true;
}

void ChildProcess::terminate(std::chrono::milliseconds grace) {
  if (pid_ <= 0) return;
  if (ended().empty()) {
    kill(-pid_, SIGTERM);  // its process group: what a wrapper command started too
    if (!wait_exit(grace)) {
      kill(-pid_, SIGKILL);
      int status = 0;
      waitpid(pid_, &status, 0);
      reaped_ = true;
      status_ = status;
    }
  }
  end_group();
}

void ChildProcess::end_group() {
  if (pid_ <= 0 || group_ended_ || kill(-pid_, 0) != 0) {
    group_ended_ = true;
    return;
  }
  kill(-pid_, SIGTERM);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(1000);
  while (kill(-pid_, 0) == 0 && std::chrono::steady_clock::now() < deadline) usleep(5000);
  kill(-pid_, SIGKILL);  // what is left (a stopped process, one that ignores SIGTERM)
  group_ended_ = true;
}

ServerThread::ServerThread(std::string name, std::function<void()> body) : name_(std::move(name)) {
  thread_ = std::thread([state = state_, body = std::move(body)] {
    try {
      body();
    } catch (const std::exception& e) {
      state->error = e.what();
    }
    state->done = true;
  });
}

ServerThread::~ServerThread() { join_for(std::chrono::milliseconds(5000)); }

std::string ServerThread::failed() const {
  if (!state_->done) return {};
  return state_->error;
}

void ServerThread::join() {
  if (thread_.joinable()) thread_.join();
}

void ServerThread::join_for(std::chrono::milliseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (!state_->done && std::chrono::steady_clock::now() < deadline) usleep(2000);
  if (!thread_.joinable()) return;
  if (state_->done)
    thread_.join();
  else
    thread_.detach();
}

std::string executable_dir() {
  std::error_code ec;
  auto p = std::filesystem::read_symlink("/proc/self/exe", ec);
  return ec ? std::string(".") : p.parent_path().string();
}

void prepare_coordinator_process(char** argv) {
  ensure_passive_openmp(argv);  // may re-execute: the slice is set in the process that goes on
  set_time_slice(kShortSliceNs);
}

void ensure_passive_openmp(char** argv) {
  if (std::getenv("OMP_WAIT_POLICY")) return;
  setenv("OMP_WAIT_POLICY", "PASSIVE", 1);
  execv("/proc/self/exe", argv);  // returns only on failure: then run on with the default policy
}

std::string loopback_tcp_endpoint() {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) throw std::runtime_error(std::string("socket: ") + std::strerror(errno));
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  addr.sin_port = 0;
  socklen_t len = sizeof addr;
  if (::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0 ||
      ::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len) != 0) {
    const std::string why = std::strerror(errno);
    ::close(fd);
    throw std::runtime_error("no free loopback port: " + why);
  }
  ::close(fd);
  return "tcp://127.0.0.1:" + std::to_string(ntohs(addr.sin_port));
}

namespace {

std::string socket_root() {
  const char* tmp = std::getenv("TMPDIR");
  return tmp && *tmp ? tmp : "/tmp";
}

// lbmdem-<pid>-... of a process that has ended: the socket directory of a coordinator killed by
// SIGKILL (or a socket file of the versions that put them straight into the root).
void remove_orphaned_socket_dirs(const std::string& root) {
  namespace fs = std::filesystem;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(root, ec)) {
    const std::string name = entry.path().filename().string();
    if (name.rfind("lbmdem-", 0) != 0) continue;
    char* end = nullptr;
    const long pid = std::strtol(name.c_str() + 7, &end, 10);
    if (pid <= 0 || !end || *end != '-' || !std::isdigit(static_cast<unsigned char>(end[1]))) continue;
    if (::kill(pid_t(pid), 0) == 0 || errno != ESRCH) continue;  // still running (or not ours to judge)
    std::error_code ignored;
    if (entry.is_directory(ignored) || entry.is_socket(ignored)) fs::remove_all(entry.path(), ignored);
  }
}

}  // namespace

SocketDir::~SocketDir() {
  if (path_.empty()) return;
  std::error_code ec;
  std::filesystem::remove_all(path_, ec);
}

std::string SocketDir::endpoint(const std::string& tag) {
  if (path_.empty()) {
    static std::atomic<int> counter{0};
    const std::string root = socket_root();
    remove_orphaned_socket_dirs(root);
    const std::string dir = root + "/lbmdem-" + std::to_string(getpid()) + "-" + std::to_string(counter++);
    if (::mkdir(dir.c_str(), 0700) != 0)
      throw std::runtime_error("cannot make the socket directory " + dir + ": " + std::strerror(errno));
    path_ = dir;
  }
  return "ipc://" + path_ + "/" + tag;
}

}  // namespace coord
