// The DEM's half of a coupling step as messages (DESIGN.md section 3, items 3-5): the request
// and the rules its reply must meet. The coordinator's hub loop and the fluid server's direct
// path (Advance.dem_link) both use these, so they send the same request and judge a reply alike.
#pragma once

#include <cstdint>

#include "coupling.pb.h"

namespace lbmdem {

// The range of a DemLink's waits (coupling.proto): its timeout, and its batch time from 0.
inline constexpr double kDemLinkShortestTimeout = 1e-3;  // s
inline constexpr double kDemLinkLongestWait = 1e6;       // s: beyond this a wait is a mistake

struct DemLimits {
  int substeps = 0;               // sub-steps per coupling step
  double max_overlap_ratio = 0;   // largest overlap / radius
  double max_particle_speed = 0;  // m/s; 0: no limit
};

// The first rule a DEM reply breaks, in the order they are checked.
enum class DemVerdict {
  kOk,
  kNoStates,       // not an Advanced reply
  kWrongStep,      // the envelope's or the reply's step is not the step asked for
  kWrongSubsteps,  // it took another number of sub-steps
  kWrongClock,     // its integer clock is not step x substeps
  kWrongSizes,     // particle arrays not of n particles
  kNotFinite,      // a non-finite state (health)
  kOverlap,        // an overlap above the limit
  kSpeed,          // a speed above the limit
};

// The DEM's Advance to `step`: one coupling step of `substeps` sub-steps, `loads` (SI) held
// constant, the contact pairs in the reply when `contacts`.
coupling::Envelope dem_advance_request(std::int64_t step, int substeps, bool contacts, coupling::HydroLoads loads);

// How the reply to dem_advance_request(step, ...) fares for n particles.
DemVerdict judge_dem_reply(const coupling::Envelope& reply, std::int64_t step, int n, const DemLimits& limits);

// The largest |v| of the states' velocities [their unit]; 0 without particles.
double max_particle_speed(const coupling::ParticleStates& states);

}  // namespace lbmdem
