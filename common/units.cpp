#include "units.hpp"

#include <cmath>

namespace lbmdem {

coupling::ParticleStates states_to_lattice(const coupling::ParticleStates& si, const LatticeUnits& u) {
  coupling::ParticleStates out;
  out.mutable_id()->CopyFrom(si.id());
  const int n = si.id_size();
  out.mutable_radius()->Resize(n, 0.0);
  out.mutable_position()->Resize(3 * n, 0.0);
  out.mutable_velocity()->Resize(3 * n, 0.0);
  out.mutable_angular_velocity()->Resize(3 * n, 0.0);
  for (int i = 0; i < n; ++i) {
    out.set_radius(i, si.radius(i) / u.dx);
    for (int a = 0; a < 3; ++a) {
      const int k = 3 * i + a;
      out.set_position(k, (si.position(k) - u.origin[a]) / u.dx);
      out.set_velocity(k, si.velocity(k) * u.dt / u.dx);
      out.set_angular_velocity(k, si.angular_velocity(k) * u.dt);
    }
  }
  return out;
}

coupling::HydroLoads loads_to_si(const coupling::HydroLoads& lattice, const LatticeUnits& u) {
  const double fs = u.rho0 * std::pow(u.dx, 4) / (u.dt * u.dt), ts = fs * u.dx;
  coupling::HydroLoads out = lattice;
  for (int k = 0; k < out.force_size(); ++k) out.set_force(k, lattice.force(k) * fs);
  for (int k = 0; k < out.torque_size(); ++k) out.set_torque(k, lattice.torque(k) * ts);
  return out;
}

}  // namespace lbmdem
