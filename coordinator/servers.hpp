// The servers of a run: started (child processes, threads of this process) or connected to,
// greeted (hello: role and capabilities against the scene), set up from the scene, watched while
// they work and ended, however the run ends. Also the choice of the coupling path, which rests
// on what the servers offer and where they run.
#pragma once

#include <sys/types.h>

#include <cstdint>
#include <iosfwd>
#include <memory>
#include <string>
#include <vector>

#include "launch.hpp"
#include "run.hpp"
#include "transport.hpp"

namespace coord {

// One server: a child process, a thread (inproc) or nothing (connected to one running elsewhere).
struct Server {
  std::string name;
  std::string endpoint;
  std::unique_ptr<ChildProcess> child;
  std::unique_ptr<ServerThread> thread;
  std::unique_ptr<lbmdem::Client> client;
  const std::int64_t* step = nullptr;  // the run's current step, for messages

  // Throws Interrupted on a signal, PeerError when the process or thread has ended.
  void check_alive() const;
  lbmdem::pb::Envelope request(lbmdem::pb::Envelope env);
  // Asks the server to end, on a fresh socket (the old one may be waiting for a reply that will
  // never come), then makes sure it has: a child is terminated, a thread is left to end.
  void shutdown(std::ostream& log);
  void kill_now();
};

class ServerSet {
 public:
  // `step`: the run's step (RunState::step), named in the servers' messages.
  ServerSet(const ResolvedScene& scene, const RunOptions& options, std::ostream& log, const std::int64_t& step);
  ~ServerSet();

  // Scenes without particles start no DEM server; scenes without fluid start no fluid server.
  void start();
  void handshake();
  void set_up();
  // Hub or direct (RunOptions::coupling): sets direct and logs the choice.
  void choose_coupling_path();
  // Shutdown requests, then the processes reaped; a second call does nothing.
  void end();
  // Ends the child processes by signal at once (after a server failed).
  void kill_now();

  std::vector<pid_t> pids() const;
  void log_memory(std::int64_t step) const;
  double timeout_seconds() const { return opt_.timeout.value_or(s_.server_timeout); }

  Server fluid, dem;
  bool direct = false;              // this run couples over the direct path
  std::int64_t direct_target = -1;  // the target of the direct request in flight (-1: none)

 private:
  void start_one(Server& server, const std::string& role);
  void start_thread(Server& server, const std::string& role);
  void handshake_one(Server& server, const std::string& role);
  void check_dem_during_direct_steps() const;

  const ResolvedScene& s_;
  const RunOptions& opt_;
  std::ostream& log_;
  const std::int64_t& step_;
  bool fluid_dem_client_ = false;  // the fluid server offers the direct path (capability dem_client)
  SocketDir sockets_;              // removed after ~ServerSet has ended the servers
};

}  // namespace coord
