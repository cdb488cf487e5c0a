// Unit conversions between the DEM's SI and the fluid's lattice units (physics.md section 1),
// for messages: the coordinator uses them on the hub path, the fluid server on the direct path
// (Advance.dem_link), so both give the same bits.
#pragma once

#include <array>

#include "coupling.pb.h"

namespace lbmdem {

struct LatticeUnits {
  double dx = 1, dt = 1, rho0 = 1;  // cell size [m], time step [s], fluid density [kg/m^3]
  std::array<double, 3> origin{};   // lattice origin [m]
};

// Particle states SI -> lattice units: positions in cell units from the lattice origin (cell i
// spans [i, i+1)), velocities u dt/dx, spins w dt, radii r/dx. Contact forces are not carried.
coupling::ParticleStates states_to_lattice(const coupling::ParticleStates& si, const LatticeUnits& u);

// Hydrodynamic loads lattice -> SI: force x rho0 dx^4 / dt^2, torque x rho0 dx^5 / dt^2.
coupling::HydroLoads loads_to_si(const coupling::HydroLoads& lattice, const LatticeUnits& u);

}  // namespace lbmdem
