// A run's timeline: the steps at which something is due (field and particle frames, reports,
// checkpoints, the fluid's instability checks), from the scene's intervals. The loop runs
// uninterrupted stretches between these events.
#pragma once

#include <algorithm>
#include <cstdint>

#include "run.hpp"
#include "scene.hpp"

namespace coord {

class Timeline {
 public:
  Timeline(const ResolvedScene& scene, const RunOptions& options)
      : s_(scene), checkpoint_every_(options.checkpoint_every) {}

  // The first step after n at which something is due (at most the last step).
  std::int64_t next_event(std::int64_t n) const {
    auto next = [n](std::int64_t every) { return (n / every + 1) * every; };
    std::int64_t e = std::min<std::int64_t>(s_.steps, next(s_.report_interval));
    if (s_.has_fluid) e = std::min(e, next(s_.field_interval));
    if (s_.has_particles) e = std::min(e, next(s_.particle_interval));
    if (checkpoint_every_ > 0) e = std::min(e, next(checkpoint_every_));
    if (s_.has_fluid) e = std::min(e, next(s_.check_interval));  // instability checks
    return e;
  }
  bool fields_due(std::int64_t step) const { return s_.has_fluid && step % s_.field_interval == 0; }
  bool particles_due(std::int64_t step) const { return s_.has_particles && step % s_.particle_interval == 0; }
  bool report_due(std::int64_t step) const { return step % s_.report_interval == 0 || step == s_.steps; }
  bool checkpoint_due(std::int64_t step) const {
    return checkpoint_every_ > 0 && step % checkpoint_every_ == 0 && step < s_.steps;
  }

 private:
  const ResolvedScene& s_;
  std::int64_t checkpoint_every_;
};

}  // namespace coord
