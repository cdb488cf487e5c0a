// dem_server: serves the DEM library over ZeroMQ (DESIGN.md section 2).
//   dem_server --bind ipc:///tmp/x.sock  [--contact linear] [--idle-timeout SECONDS]
#include <CLI/CLI.hpp>

#include <iostream>

#include "dem_service.hpp"

int main(int argc, char** argv) {
  CLI::App app{
      "DEM server (spheres; linear, Hertz-Mindlin or JKR adhesive contacts) speaking the lbmdem coupling protocol"};
  std::string endpoint;
  double idle_timeout = 0;
  std::string contact(dem::kLinear);
  app.add_option("--contact", contact, "contact model: " + dem::contact_model_list() + " (parameters below)")
      ->capture_default_str();
  app.footer(dem::contact_models_help());
  app.add_option("--bind", endpoint, "ZeroMQ endpoint to bind (tcp://*:5555, ipc://..., )")->required();
  app.add_option("--idle-timeout", idle_timeout, "exit when no request arrives for this many seconds (0 = never)");
  CLI11_PARSE(app, argc, argv);
  try {
    const bool ok = dem_service::serve(lbmdem::process_context(), endpoint, contact,
                                       std::chrono::milliseconds(static_cast<long>(idle_timeout * 1000)));
    if (!ok) {
      std::cerr << "dem_server: no request for " << idle_timeout << " s, coordinator gone; exiting\n";
      return 3;
    }
  } catch (const std::invalid_argument& e) {  // e.g. an unknown --contact model
    std::cerr << "dem_server: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "dem_server: " << e.what() << "\n";
    return 3;
  }
  return 0;
}
