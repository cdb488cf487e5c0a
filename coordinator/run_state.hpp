// What a run knows between its steps: the step reached, the latest particle states and loads,
// the latest health of each server, the contact pairs of the last event and the run's maxima.
// The coupling loop writes it; the output, the checkpoint and the summary read it.
#pragma once

#include <atomic>
#include <cstdint>
#include <stdexcept>
#include <vector>

#include "coupling.pb.h"

namespace coord {

struct RunState {
  std::int64_t step = 0;                    // the last step completed and accepted
  lbmdem::coupling::ParticleStates states;  // SI, latest from the DEM server
  lbmdem::coupling::HydroLoads loads;       // SI, latest from the fluid server
  lbmdem::coupling::Health fluid_health, dem_health;
  bool have_fluid_health = false;
  std::vector<std::int64_t> contact_pairs;  // id pairs at the last event step
  std::vector<std::int64_t> wall_contacts;  // ids of the particles touching a wall then
  double max_mach = 0, max_overlap = 0, max_particle_speed = 0;
  std::int64_t coupled_requests = 0;  // requests to the fluid server that carried particles
};

// The run became numerically unstable: exit 4.
class Unstable : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// SIGINT or SIGTERM arrived: exit 130.
struct Interrupted {
  int signal;
};

// The signal caught since the run began (0: none); set by run.cpp's handler.
extern std::atomic<int> g_run_signal;
inline void throw_if_interrupted() {
  if (const int sig = g_run_signal.load()) throw Interrupted{sig};
}

}  // namespace coord
