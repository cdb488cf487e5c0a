#include <google/protobuf/util/json_util.h>

#include <cmath>

#include "atomic_file.hpp"
#include "duct.hpp"
#include "run_record.hpp"
#include "summary.pb.h"

namespace coord {

// summary.json (proto/summary.proto): the run's final figures, written atomically.
void RunRecord::write_summary(const std::string& status, const std::string& message) const {
  lbmdem::summary::Summary sum;
  sum.set_scene_name(s_.name);
  sum.set_status(status);
  sum.set_message(message);
  sum.set_steps(st_.step);
  sum.set_simulated_time(st_.step * s_.dt);
  const double wall = ledger_.wall_seconds();
  sum.set_wall_seconds(wall);
  if (s_.has_fluid) {
    sum.set_fluid_cells(s_.fluid.cells());
    sum.set_mlups(wall > 0 ? double(s_.fluid.cells()) * st_.step / wall / 1e6 : 0);
    const double u_scale = s_.fluid.dx / s_.fluid.dt;
    if (st_.fluid_health.mean_velocity_size() == 3) {
      sum.set_mean_velocity_x(st_.fluid_health.mean_velocity(0) * u_scale);
      sum.set_mean_velocity_y(st_.fluid_health.mean_velocity(1) * u_scale);
      sum.set_mean_velocity_z(st_.fluid_health.mean_velocity(2) * u_scale);
    }
  }
  sum.set_particles(st_.states.id_size());
  sum.set_dem_substeps_total(s_.has_particles ? st_.step * s_.dem_substeps : 0);
  sum.set_fluid_seconds(ledger_.fluid_seconds);
  sum.set_dem_seconds(ledger_.dem_seconds);
  sum.set_output_seconds(ledger_.output_seconds);
  sum.set_coupling_seconds(std::max(
      0.0, wall - ledger_.fluid_seconds - (ledger_.dem_seconds - ledger_.dem_overlapped) - ledger_.output_seconds));
  sum.set_dem_overlapped_seconds(ledger_.dem_overlapped);
  sum.set_coordinator_cpu_seconds(ledger_.coordinator_cpu());
  sum.set_messaging_cpu_seconds(ledger_.messaging_cpu());
  if (s_.has_fluid && s_.has_particles) sum.set_coupling(servers_.direct ? "direct" : "hub");
  sum.set_link_codec_seconds(ledger_.link_codec);
  sum.set_coupled_requests(st_.coupled_requests);
  sum.set_fluid_wait_overhead_seconds(std::max(0.0, ledger_.fluid_wait - ledger_.fluid_request_compute));
  sum.set_dem_wait_overhead_seconds(std::max(0.0, ledger_.dem_wait - ledger_.dem_seconds));
  sum.set_max_mach(st_.max_mach);
  sum.set_max_overlap_ratio(st_.max_overlap);
  sum.set_kinetic_energy(st_.dem_health.kinetic_energy());
  sum.set_max_particle_speed(st_.max_particle_speed);
  if (s_.has_particles && status == "done") {
    std::int64_t singles = 0;
    for (const auto& g : run_agglomerates(s_, st_)) {
      if (g.ids.size() < 2) {
        ++singles;
        continue;
      }
      auto* a = sum.add_agglomerates();
      a->set_size(std::int64_t(g.ids.size()));
      for (double c : g.centre) a->add_centre(c);
      for (auto id : g.ids) a->add_ids(id);
    }
    sum.set_agglomerate_count(sum.agglomerates_size());
    sum.set_single_particles(singles);
  }
  if (s_.duct_error_plane && !last_ux_plane_.empty() && status == "done") {
    const double g_over_mu = s_.fluid.pressure_gradient[0] / (s_.fluid.rho0 * s_.fluid.nu);
    const DuctComparison c = compare_duct(last_ux_plane_, s_.fluid.ny, s_.fluid.nz, s_.fluid.dx, g_over_mu);
    sum.set_duct_l2_error(c.l2_error);
    sum.set_duct_max_velocity(c.max_velocity);
    sum.set_duct_exact_max_velocity(c.exact_max_velocity);
    log_ << "coordinator: duct cross-section x = " << *s_.duct_error_plane << ": relative L2 error of u_x "
         << c.l2_error << ", u_max " << c.max_velocity << " m/s (exact " << c.exact_max_velocity << ")\n";
  }
  // Nothing non-finite is written (JSON has no number for it): such a figure is written as 0
  // and named in the message.
  std::string not_finite;
  const auto* refl = sum.GetReflection();
  const auto* desc = sum.GetDescriptor();
  for (int k = 0; k < desc->field_count(); ++k) {
    const auto* fd = desc->field(k);
    if (fd->is_repeated() || fd->cpp_type() != google::protobuf::FieldDescriptor::CPPTYPE_DOUBLE) continue;
    if (std::isfinite(refl->GetDouble(sum, fd))) continue;
    refl->SetDouble(&sum, fd, 0.0);
    not_finite += (not_finite.empty() ? "" : ", ") + fd->name();
  }
  if (!not_finite.empty())
    sum.set_message(sum.message() + (sum.message().empty() ? "" : "; ") + "not finite, written as 0: " + not_finite);
  std::string json;
  google::protobuf::util::JsonPrintOptions po;
  po.add_whitespace = true;
  po.always_print_primitive_fields = true;
  po.preserve_proto_field_names = true;
  (void)google::protobuf::util::MessageToJsonString(sum, &json, po);
  write_atomically(opt_.out_dir / "summary.json", json);  // a reader never sees half a summary
}

}  // namespace coord
