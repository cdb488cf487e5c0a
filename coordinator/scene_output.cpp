// Scene section: output (intervals, the first frame, the duct comparison plane).
#include <algorithm>

#include "scene_sections.hpp"

namespace coord {

namespace sc = lbmdem::scene;

void resolve_output(const Where& root, ResolvedScene& r) {
  const Where wo = root.child("output");
  const sc::Output& o = r.scene.output();
  auto interval = [&](const char* field, bool has, std::int64_t v, std::int64_t dflt) {
    if (!has) return dflt;
    if (v < 1) wo.fail(field, "must be >= 1 step, got " + std::to_string(v));
    return v;
  };
  r.field_interval = interval("field_interval", o.has_field_interval(), o.field_interval(), r.steps);
  r.particle_interval = interval("particle_interval", o.has_particle_interval(), o.particle_interval(), r.steps);
  r.report_interval = interval("report_interval", o.has_report_interval(), o.report_interval(),
                               std::max<std::int64_t>(1, r.steps / 100));
  r.write_initial = o.has_write_initial() ? o.write_initial() : true;
  const OutputEstimate e = estimate_output(r);
  if (e.bytes > kLargeOutputBytes)
    r.warnings.push_back("the run will write about " + num(e.bytes / 1e9) + " GB to --out (" +
                         std::to_string(e.field_frames) + " field frames of " + num(e.field_frame_bytes / 1e6) +
                         " MB, " + std::to_string(e.particle_frames) + " particle frames of " +
                         num(e.particle_frame_bytes / 1e6) + " MB, " + std::to_string(e.series_rows) +
                         " series rows); raise output.field_interval or output.particle_interval if that is "
                         "more than you need");
}

namespace {
// Per frame beyond its datasets: its HDF5 group, dataset headers and attributes, and its block
// in run.xdmf. Measured on runs of 201 frames: 1.3 KB + 1.2 KB for a field frame (three
// datasets), 2.9 KB + 2.0 KB for a particle frame (eight).
constexpr double kFieldFrameOverhead = 2.5e3;
constexpr double kParticleFrameOverhead = 5e3;
// A series.csv row: 19 numbers, 120 B in those runs, up to about 320 B with every column busy.
constexpr double kSeriesRowBytes = 200;
// run.h5's root attributes (the scene text comes on top), the series header, summary.json.
constexpr double kFixedOutputBytes = 16e3;
}  // namespace

OutputEstimate estimate_output(const ResolvedScene& r) {
  OutputEstimate e;
  const std::int64_t initial = r.write_initial ? 1 : 0;
  if (r.has_fluid) {
    e.field_frames = r.steps / r.field_interval + initial;
    // density, velocity (3) and solid fraction, 8 bytes each per cell.
    e.field_frame_bytes = double(r.fluid.cells()) * 5 * 8 + kFieldFrameOverhead;
  }
  if (r.has_particles) {
    e.particle_frames = r.steps / r.particle_interval + initial;
    // id and radius, then position, velocity, angular velocity, hydro force and torque, contact
    // force (3 each), 8 bytes each per particle.
    e.particle_frame_bytes = double(r.dem.particles().id_size()) * (2 + 6 * 3) * 8 + kParticleFrameOverhead;
  }
  e.series_rows = r.steps / r.report_interval + (r.steps % r.report_interval != 0 ? 1 : 0);
  e.series_bytes = double(e.series_rows) * kSeriesRowBytes;
  e.bytes = double(e.field_frames) * e.field_frame_bytes + double(e.particle_frames) * e.particle_frame_bytes +
            e.series_bytes + kFixedOutputBytes + double(r.text.size());
  return e;
}

double output_bytes_estimate(const ResolvedScene& r) { return estimate_output(r).bytes; }

// The plane of the duct comparison (summary.json duct_l2_error): a periodic x duct driven along x.
void resolve_duct_error_plane(const Where& root, ResolvedScene& r) {
  const Where wo = root.child("output");
  const sc::Output& o = r.scene.output();
  if (!o.has_duct_error_plane()) return;
  if (!r.has_fluid) wo.fail("duct_error_plane", "needs a fluid");
  if (!r.periodic[0] || r.periodic[1] || r.periodic[2])
    wo.fail("duct_error_plane", "the duct comparison needs periodic x and walls in y and z");
  if (r.fluid.pressure_gradient[1] != 0 || r.fluid.pressure_gradient[2] != 0 || r.fluid.pressure_gradient[0] == 0)
    wo.fail("duct_error_plane", "the duct comparison needs a pressure gradient along x only");
  if (!r.fluid.solid.empty()) wo.fail("duct_error_plane", "the duct comparison needs a duct without obstacles");
  if (o.duct_error_plane() < 0 || o.duct_error_plane() >= r.fluid.nx)
    wo.fail("duct_error_plane", "must be an x index in [0, " + std::to_string(r.fluid.nx) + ")");
  r.duct_error_plane = o.duct_error_plane();
}

}  // namespace coord
