// fluid_server: serves the LBM fluid library over ZeroMQ (DESIGN.md section 2).
//   fluid_server --bind ipc:///tmp/x.sock  [--idle-timeout SECONDS]
#include <CLI/CLI.hpp>

#include <iostream>

#include "fluid_service.hpp"

int main(int argc, char** argv) {
  CLI::App app{"LBM fluid server (D3Q19 BGK, Guo forcing) speaking the lbmdem coupling protocol"};
  std::string endpoint;
  double idle_timeout = 0;
  app.add_option("--bind", endpoint, "ZeroMQ endpoint to bind (tcp://*:5555, ipc://..., )")->required();
  app.add_option("--idle-timeout", idle_timeout, "exit when no request arrives for this many seconds (0 = never)");
  CLI11_PARSE(app, argc, argv);
  try {
    const bool ok = fluid_service::serve(lbmdem::process_context(), endpoint,
                                         std::chrono::milliseconds(static_cast<long>(idle_timeout * 1000)));
    if (!ok) {
      std::cerr << "fluid_server: no request for " << idle_timeout << " s, coordinator gone; exiting\n";
      return 3;
    }
  } catch (const std::exception& e) {
    std::cerr << "fluid_server: " << e.what() << "\n";
    return 3;
  }
  return 0;
}
