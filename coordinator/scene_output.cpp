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
}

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
