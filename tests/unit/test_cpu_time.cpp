// Unit tests of coordinator/cpu_time.hpp: the CPU time of the calling thread and of the ZeroMQ
// background threads of this process and of a process tree.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <string>
#include <zmq.hpp>

#include "cpu_time.hpp"

namespace {

// `n` round trips over ipc between two PAIR sockets of `ctx`: its I/O thread moves them. False
// on any failure (also used in a forked child, without the test macros).
bool ping_pong(zmq::context_t& ctx, const std::string& endpoint, int n) {
  try {
    zmq::socket_t a(ctx, zmq::socket_type::pair), b(ctx, zmq::socket_type::pair);
    a.bind(endpoint);
    b.connect(endpoint);
    for (int i = 0; i < n; ++i) {
      zmq::message_t m;
      a.send(zmq::str_buffer("ping"), zmq::send_flags::none);
      if (!b.recv(m, zmq::recv_flags::none)) return false;
      b.send(zmq::str_buffer("pong"), zmq::send_flags::none);
      if (!a.recv(m, zmq::recv_flags::none)) return false;
    }
    return true;
  } catch (const zmq::error_t&) {
    return false;
  }
}

TEST(CpuTime, CallingThreadCountsItsOwnWork) {
  const double t0 = coord::calling_thread_cpu_seconds();
  const auto w0 = std::chrono::steady_clock::now();
  volatile double sink = 0;
  while (std::chrono::steady_clock::now() - w0 < std::chrono::milliseconds(30)) sink = sink + 1.0;
  const double used = coord::calling_thread_cpu_seconds() - t0;
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - w0).count();
  EXPECT_GT(used, 0.0);
  EXPECT_LE(used, wall + 1e-3);  // one thread cannot use more CPU than wall time (1 ms: clock reads)
}

// Ends the forked process group however the test leaves.
struct KillGroup {
  pid_t group;
  ~KillGroup() {
    kill(-group, SIGKILL);
    int status = 0;
    waitpid(group, &status, 0);
  }
};

// A grandchild process (a server started through a shell) moves messages on its own I/O thread:
// process_trees finds it from its grandparent and messaging_cpu_seconds counts it, and this
// process's own I/O thread in any case.
TEST(CpuTime, MessagingCountsTheZmqThreadsOfAProcessTree) {
  const std::string dir = ::testing::TempDir();
  int ready[2];
  ASSERT_EQ(pipe(ready), 0);
  const pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    prctl(PR_SET_PDEATHSIG, SIGKILL);  // never outlive the test
    setpgid(0, 0);
    close(ready[0]);
    if (fork() == 0) {
      prctl(PR_SET_PDEATHSIG, SIGKILL);
      zmq::context_t ctx(1);
      if (!ping_pong(ctx, "ipc://" + dir + "cpu_time_grandchild_" + std::to_string(getpid()), 3000)) _exit(1);
      const char byte = 1;
      (void)!write(ready[1], &byte, 1);
      pause();  // keeps the context (and its I/O thread) alive until killed
      _exit(0);
    }
    close(ready[1]);  // the grandchild's end only: its death ends the parent's read
    pause();
    _exit(0);
  }
  setpgid(child, child);
  const KillGroup guard{child};
  close(ready[1]);
  char byte = 0;
  ASSERT_EQ(read(ready[0], &byte, 1), 1) << "the grandchild could not move its messages";
  close(ready[0]);
  const double alone = coord::messaging_cpu_seconds(coord::process_trees({}));
  const double with_tree = coord::messaging_cpu_seconds(coord::process_trees({child}));
  EXPECT_GT(with_tree - alone, 0.0) << "the grandchild's I/O thread";

  zmq::context_t ctx(1);
  ASSERT_TRUE(ping_pong(ctx, "ipc://" + dir + "cpu_time_self_" + std::to_string(getpid()), 3000));
  EXPECT_GT(coord::messaging_cpu_seconds(coord::process_trees({})), alone) << "this process's own I/O thread";
}

}  // namespace
