// Helpers for the DEM conformance kit: a DEM process started from a command line with
// "{endpoint}", private ipc:// endpoints under /tmp, raw REQ requests (bytes in, bytes out, with
// a timeout) and a small DEM set-up. Every wait has a timeout; a DemProcess kills its process
// group when it goes out of scope.
#pragma once

#include <fcntl.h>
#include <signal.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include <google/protobuf/descriptor.h>
#include <google/protobuf/message.h>
#include <zmq.hpp>

#include "transport.hpp"

namespace conformance {

namespace pb = lbmdem::pb;
using namespace std::chrono_literals;

// Thrown (from Client's `alive` callback) when the process ended while we waited for it.
struct ProcessExited : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// A private path stem under /tmp: /tmp/lbmdem-conformance-<pid>-<n>-<tag>.
inline std::string private_stem(const std::string& tag) {
  static std::atomic<int> counter{0};
  return "/tmp/lbmdem-conformance-" + std::to_string(::getpid()) + "-" + std::to_string(counter++) + "-" + tag;
}

inline std::string read_text(const std::string& path) {
  std::ifstream in(path);
  std::ostringstream out;
  out << in.rdbuf();
  return out.str();
}

// One process started through /bin/sh -c "exec COMMAND" in its own process group, with stdout
// and stderr to a log file and the repository root as working directory.
class DemProcess {
 public:
  DemProcess() = default;
  DemProcess(const DemProcess&) = delete;
  DemProcess& operator=(const DemProcess&) = delete;
  ~DemProcess() { stop(); }

  // `command` holds "{endpoint}", replaced by `endpoint`.
  void start(std::string command, const std::string& endpoint, const std::string& log_path) {
    const auto at = command.find("{endpoint}");
    if (at == std::string::npos) throw std::invalid_argument("DEM command without {endpoint}: " + command);
    command.replace(at, 10, endpoint);
    command_ = command;
    log_path_ = log_path;
    const std::string shell_command = "exec " + command;
    const std::string workdir = LBMDEM_SOURCE_DIR;
    const pid_t pid = ::fork();
    if (pid < 0) throw std::runtime_error("fork failed");
    if (pid == 0) {  // child: async-signal-safe calls only, then exec
      ::setpgid(0, 0);
      const int log = ::open(log_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      const int null = ::open("/dev/null", O_RDONLY);
      if (null >= 0) ::dup2(null, 0);
      if (log >= 0) {
        ::dup2(log, 1);
        ::dup2(log, 2);
      }
      if (::chdir(workdir.c_str()) != 0) ::_exit(126);
      ::execl("/bin/sh", "sh", "-c", shell_command.c_str(), static_cast<char*>(nullptr));
      ::_exit(127);
    }
    ::setpgid(pid, pid);  // also here: no race with kill(-pid)
    pid_ = pid;
    exit_status_.reset();
  }

  // True while the process runs (reaps it when it has ended).
  bool running() {
    if (pid_ <= 0) return false;
    if (exit_status_) return false;
    int status = 0;
    const pid_t r = ::waitpid(pid_, &status, WNOHANG);
    if (r == pid_) {
      exit_status_ = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
      return false;
    }
    return true;
  }

  // Waits up to `timeout` for the process to end; its exit code (128 + signal), or nullopt.
  std::optional<int> wait_exit(std::chrono::milliseconds timeout) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (running()) {
      if (std::chrono::steady_clock::now() > deadline) return std::nullopt;
      std::this_thread::sleep_for(10ms);
    }
    return exit_status_;
  }

  // For Client's `alive` callback.
  void check_alive() {
    if (!running())
      throw ProcessExited("DEM process exited with status " + std::to_string(exit_status_.value_or(-1)) + " (" +
                          command_ + "); its output: " + log());
  }

  // SIGTERM to the group, SIGKILL after 2 s; reaps. Safe to call twice.
  void stop() {
    if (pid_ <= 0) return;
    if (running()) {
      ::kill(-pid_, SIGTERM);
      if (!wait_exit(2000ms)) {
        ::kill(-pid_, SIGKILL);
        wait_exit(2000ms);
      }
    }
    ::kill(-pid_, SIGKILL);  // anything the process left behind in its group
    pid_ = -1;
  }

  std::string log() const { return read_text(log_path_); }
  std::optional<int> exit_status() const { return exit_status_; }
  const std::string& command() const { return command_; }

 private:
  pid_t pid_ = -1;
  std::optional<int> exit_status_;
  std::string command_, log_path_;
};

// Sends `bytes` on a fresh REQ socket and returns the reply bytes, or nullopt after `timeout`.
inline std::optional<std::string> raw_request(const std::string& endpoint, const std::string& bytes,
                                              std::chrono::milliseconds timeout = 10000ms) {
  zmq::socket_t socket(lbmdem::process_context(), zmq::socket_type::req);
  socket.set(zmq::sockopt::linger, 0);
  socket.connect(endpoint);
  zmq::pollitem_t out{socket.handle(), 0, ZMQ_POLLOUT, 0};
  if (zmq::poll(&out, 1, timeout) <= 0) return std::nullopt;
  socket.send(zmq::buffer(bytes), zmq::send_flags::none);
  zmq::pollitem_t in{socket.handle(), 0, ZMQ_POLLIN, 0};
  if (zmq::poll(&in, 1, timeout) <= 0) return std::nullopt;
  zmq::message_t reply;
  if (!socket.recv(reply, zmq::recv_flags::dontwait)) return std::nullopt;
  return reply.to_string();
}

inline std::string serialize(const pb::Envelope& env) {
  std::string bytes;
  env.SerializeToString(&bytes);
  return bytes;
}

// Sets a double field of `msg` by name when this build's proto has it (contact parameters that
// other models need, e.g. youngs_modulus); returns whether it did.
inline bool set_if_present(google::protobuf::Message& msg, const std::string& field, double value) {
  const auto* f = msg.GetDescriptor()->FindFieldByName(field);
  if (!f || f->is_repeated() || f->cpp_type() != google::protobuf::FieldDescriptor::CPPTYPE_DOUBLE) return false;
  msg.GetReflection()->SetDouble(&msg, f, value);
  return true;
}

inline bool set_bool_if_present(google::protobuf::Message& msg, const std::string& field, bool value) {
  const auto* f = msg.GetDescriptor()->FindFieldByName(field);
  if (!f || f->is_repeated() || f->cpp_type() != google::protobuf::FieldDescriptor::CPPTYPE_BOOL) return false;
  msg.GetReflection()->SetBool(&msg, f, value);
  return true;
}

// The values of a repeated int64 field by name (empty when this build's proto lacks it).
inline std::vector<std::int64_t> repeated_int64(const google::protobuf::Message& msg, const std::string& field) {
  std::vector<std::int64_t> out;
  const auto* f = msg.GetDescriptor()->FindFieldByName(field);
  if (!f || !f->is_repeated() || f->cpp_type() != google::protobuf::FieldDescriptor::CPPTYPE_INT64) return out;
  const auto* r = msg.GetReflection();
  for (int i = 0; i < r->FieldSize(msg, f); ++i) out.push_back(r->GetRepeatedInt64(msg, f, i));
  return out;
}

// Appends one particle (SI) to a DEM set-up.
inline void add_particle(pb::DemSetup& s, std::int64_t id, double radius, double density, std::array<double, 3> x,
                         std::array<double, 3> v = {0, 0, 0}, std::array<double, 3> w = {0, 0, 0}, int kind = 0) {
  auto* p = s.mutable_particles();
  p->add_id(id);
  p->add_radius(radius);
  for (int k = 0; k < 3; ++k) p->add_position(x[k]);
  for (int k = 0; k < 3; ++k) p->add_velocity(v[k]);
  for (int k = 0; k < 3; ++k) p->add_angular_velocity(w[k]);
  s.add_density(density);
  s.add_kind(kind);
}

// Contact parameters every DEM model of this project reads (glass-like spheres of 0.5 mm).
inline void set_contact(pb::DemSetup& s, const std::string& model) {
  s.set_contact_model(model);
  s.set_normal_stiffness(1000.0);
  s.set_tangential_stiffness(0.0);  // 2/7 k_N
  s.set_restitution(0.5);
  s.set_friction(0.4);
  s.set_surface_energy(0.0);
  // Elastic models: a soft material (the fields exist only once the proto has them).
  set_if_present(s, "youngs_modulus", 1e7);
  set_if_present(s, "poisson_ratio", 0.3);
}

}  // namespace conformance
