// Writes the seed corpora of the envelope fuzz targets:  fuzz_make_corpus DIR
//   DIR/fluid_service/*.bin, DIR/dem_service/*.bin  sessions (fuzz_common.hpp format)
//   DIR/client_reply/*.bin                          single replies
// and replays each session through the real service, printing every reply's status, so that a
// seed that no longer gets past set-up is seen. The DEM set-ups are the embedded default scene's
// (JKR), cut to a few particles, as the coordinator sends them; the fluid ones are small lattices.
// tests/fuzz/corpus/ holds the committed output.
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

#include "dem_service.hpp"
#include "fluid_service.hpp"
#include "fuzz_common.hpp"
#include "scene.hpp"

namespace {

namespace pb = lbmdem::pb;
namespace fs = std::filesystem;

std::uint64_t g_sequence = 0;

pb::Envelope envelope(std::int64_t step = 0) {
  pb::Envelope e;
  e.set_protocol_version(lbmdem::kProtocolVersion);
  e.set_sequence(++g_sequence);
  e.set_step(step);
  return e;
}

std::string bytes(const pb::Envelope& e) {
  std::string out;
  e.SerializeToString(&out);
  return out;
}

std::string hello() {
  auto e = envelope();
  e.mutable_hello()->set_client_name("coordinator");
  e.mutable_hello()->set_client_version(LBMDEM_VERSION);
  return bytes(e);
}

std::string shutdown() {
  auto e = envelope();
  e.mutable_shutdown();
  return bytes(e);
}

std::string snapshot(bool fields, bool particles) {
  auto e = envelope();
  e.mutable_snapshot_request()->set_fields(fields);
  e.mutable_snapshot_request()->set_particles(particles);
  return bytes(e);
}

// ---- fluid ------------------------------------------------------------------------------------

pb::Envelope fluid_setup(int nx, int ny, int nz, bool walls_z, const std::string& precision,
                         const std::string& method) {
  auto e = envelope();
  auto* f = e.mutable_setup()->mutable_fluid();
  f->set_nx(nx), f->set_ny(ny), f->set_nz(nz);
  f->set_periodic_x(true), f->set_periodic_y(true), f->set_periodic_z(!walls_z);
  f->set_tau(0.8);
  for (double v : {1e-5, 0.0, 0.0}) f->add_body_force(v);
  for (double v : {0.01, 0.0, 0.0}) f->add_initial_velocity(v);
  if (walls_z) {
    std::string solid(std::size_t(nx) * ny * nz, '\0');
    for (int y = 0; y < ny; ++y)
      for (int x = 0; x < nx; ++x) {
        solid[std::size_t(x + nx * y)] = 1;
        solid[std::size_t(x + nx * (y + ny * (nz - 1)))] = 1;
      }
    f->set_solid(solid);
  }
  f->set_precision(precision);
  f->set_initial_density(1.0);
  f->set_threads(1);
  f->set_solid_fraction(method);
  f->set_sampling_points(4);
  return e;
}

std::string fluid_advance(std::int64_t step, std::int64_t steps, int particles, double shift, bool health) {
  auto e = envelope(step);
  auto* a = e.mutable_advance();
  a->set_steps(steps);
  a->set_health(health);
  for (int i = 0; i < particles; ++i) {
    auto* p = a->mutable_particles();
    p->add_id(10 + i);
    p->add_radius(2.5);
    for (double v : {4.0 + 5.0 * i + shift, 5.0, 5.5}) p->add_position(v);
    for (double v : {0.01, 0.0, -0.002}) p->add_velocity(v);
    for (double v : {0.0, 0.001, 0.0}) p->add_angular_velocity(v);
  }
  return bytes(e);
}

std::vector<std::pair<std::string, std::vector<std::string>>> fluid_sessions() {
  std::vector<std::pair<std::string, std::vector<std::string>>> out;
  out.push_back({"hello", {hello()}});
  out.push_back({"periodic_double",
                 {hello(), bytes(fluid_setup(8, 8, 8, false, "double", "linear")), fluid_advance(1, 1, 0, 0, true),
                  fluid_advance(3, 2, 0, 0, false), snapshot(true, false), shutdown()}});
  out.push_back({"walls_float_particle",
                 {hello(), bytes(fluid_setup(12, 10, 11, true, "float", "linear")), fluid_advance(1, 1, 1, 0, true),
                  fluid_advance(2, 1, 1, 0.3, true), snapshot(true, false)}});
  out.push_back({"sampling_two_particles",
                 {bytes(fluid_setup(14, 10, 11, true, "double", "sampling")), fluid_advance(1, 1, 2, 0, false),
                  fluid_advance(2, 1, 2, 0.1, true), fluid_advance(3, 1, 0, 0, true), shutdown()}});
  out.push_back({"plain_particle",
                 {bytes(fluid_setup(10, 10, 10, false, "float", "plain")), fluid_advance(2, 2, 1, 0, true),
                  snapshot(true, false)}});
  {  // the refusals: advance before set-up, wrong clock, wrong version, a body the server does not take
    auto v = envelope();
    v.set_protocol_version(pb::VERSION_UNSPECIFIED);
    v.mutable_hello();
    auto other = envelope();
    other.mutable_ack();
    out.push_back({"refusals",
                   {fluid_advance(1, 1, 0, 0, false), bytes(v), bytes(other),
                    bytes(fluid_setup(6, 6, 6, false, "double", "linear")), fluid_advance(5, 1, 0, 0, false),
                    std::string("\x0a\xff\xff", 3)}});
  }
  return out;
}

// ---- DEM --------------------------------------------------------------------------------------

// The default scene's DEM set-up, as the coordinator sends it, cut to `n` particles, the second
// moved against the first (in contact) when `touching`.
pb::DemSetup default_dem(int n, bool touching) {
  const coord::ResolvedScene scene = coord::parse_scene(coord::embedded_default_scene(), "<embedded default>");
  pb::DemSetup d = scene.dem;
  pb::ParticleStates* p = d.mutable_particles();
  auto cut = [n](auto* field, int per) { field->Truncate(std::min(field->size(), n * per)); };
  cut(p->mutable_id(), 1), cut(p->mutable_radius(), 1), cut(p->mutable_position(), 3);
  cut(p->mutable_velocity(), 3), cut(p->mutable_angular_velocity(), 3), cut(p->mutable_contact_force(), 3);
  cut(d.mutable_density(), 1), cut(d.mutable_kind(), 1);
  if (touching && n >= 2) {
    for (int a = 0; a < 3; ++a) p->set_position(3 + a, p->position(a));
    p->set_position(3, p->position(0) + 1.98 * p->radius(0));
    if (p->velocity_size() >= 6) p->set_velocity(3, -0.01);
  }
  return d;
}

pb::DemSetup as_linear(pb::DemSetup d) {
  d.set_contact_model("linear");
  d.set_surface_energy(0);
  for (auto& w : *d.mutable_walls()) w.clear_surface_energy();
  if (d.normal_stiffness() <= 0) d.set_normal_stiffness(50.0);
  if (d.tangential_stiffness() <= 0) d.set_tangential_stiffness(20.0);
  return d;
}

std::string dem_setup(const pb::DemSetup& d) {
  auto e = envelope();
  *e.mutable_setup()->mutable_dem() = d;
  return bytes(e);
}

std::string dem_advance(const pb::DemSetup& d, std::int64_t step, std::int64_t steps, bool loads, bool contacts) {
  auto e = envelope(step);
  auto* a = e.mutable_advance();
  a->set_steps(steps);
  a->set_substeps(d.substeps_per_step());
  a->set_contacts(contacts);
  if (loads) {
    auto* l = a->mutable_loads();
    for (int i = 0; i < d.particles().id_size(); ++i) {
      l->add_id(d.particles().id(i));
      for (double v : {1e-12, 0.0, -2e-12}) l->add_force(v);
      for (double v : {0.0, 1e-18, 0.0}) l->add_torque(v);
    }
  }
  return bytes(e);
}

std::vector<std::pair<std::string, std::vector<std::string>>> dem_sessions(const pb::DemSetup& base) {
  const pb::DemSetup pair = base;
  std::vector<std::pair<std::string, std::vector<std::string>>> out;
  out.push_back({"hello", {hello()}});
  out.push_back({"pair",
                 {hello(), dem_setup(pair), dem_advance(pair, 1, 1, true, true), dem_advance(pair, 3, 2, true, true),
                  snapshot(false, true), shutdown()}});
  out.push_back({"no_loads", {dem_setup(pair), dem_advance(pair, 1, 1, false, false), snapshot(false, true)}});
  {
    auto e = envelope(4);  // clock mismatch, then wrong sub-steps
    e.mutable_advance()->set_steps(1);
    e.mutable_advance()->set_substeps(pair.substeps_per_step() + 1);
    out.push_back(
        {"refusals", {snapshot(false, true), dem_setup(pair), bytes(e), dem_advance(pair, 2, 1, true, false)}});
  }
  return out;
}

void write(const fs::path& file, const std::string& data) { std::ofstream(file, std::ios::binary) << data; }

template <class Service>
void replay(const std::string& name, const std::string& model, const std::vector<std::string>& msgs, Service& service) {
  lbmdem::ServeResult result;
  std::cout << name << (model.empty() ? "" : " [" + model + "]") << ":";
  for (const auto& m : msgs) {
    pb::Envelope reply;
    lbmdem_fuzz::serve_one(
        m, [&](const pb::Envelope& r, lbmdem::ServeResult& res) { return service.handle(r, res); },
        [](const pb::Envelope&) { return true; }, result, &reply);
    std::cout << " " << (reply.status().code() == pb::Status::OK ? "ok" : "error(" + reply.status().message() + ")");
  }
  std::cout << "\n";
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::cerr << "usage: fuzz_make_corpus DIR\n";
    return 2;
  }
  const fs::path dir = argv[1];
  for (const char* sub : {"fluid_service", "dem_service", "client_reply"}) fs::create_directories(dir / sub);

  for (const auto& [name, msgs] : fluid_sessions()) {
    write(dir / "fluid_service" / (name + ".bin"), lbmdem_fuzz::join_messages(msgs));
    fluid_service::FluidService service;
    replay(name, "", msgs, service);
  }

  const auto models = dem::DemSystem::available_contact_models();
  for (std::size_t m = 0; m < models.size(); ++m) {
    pb::DemSetup d = default_dem(4, true);
    if (models[m].name == "linear")
      d = as_linear(d);
    else
      d.set_contact_model(models[m].name);
    if (!models[m].adhesive) d.set_surface_energy(0);
    for (const auto& [name, msgs] : dem_sessions(d)) {
      const std::string session = std::string(1, static_cast<char>(m)) + lbmdem_fuzz::join_messages(msgs);
      write(dir / "dem_service" / (models[m].name + "_" + name + ".bin"), session);
      dem_service::DemService service(models[m].name);
      replay(name, models[m].name, msgs, service);
    }
  }

  // Replies as a server sends them (sequence 1: the first request of a fresh client).
  auto reply = [](auto fill) {
    pb::Envelope e;
    e.set_protocol_version(lbmdem::kProtocolVersion);
    e.set_sequence(1);
    e.set_step(7);
    fill(e);
    return bytes(e);
  };
  write(dir / "client_reply" / "ok_advanced.bin", reply([](pb::Envelope& e) {
          e.mutable_status()->set_code(pb::Status::OK);
          e.mutable_advanced()->set_step(7);
          e.mutable_advanced()->mutable_health()->set_finite(true);
        }));
  write(dir / "client_reply" / "error.bin", reply([](pb::Envelope& e) {
          e.mutable_status()->set_code(pb::Status::ERROR);
          e.mutable_status()->set_message("advance before setup");
        }));
  write(dir / "client_reply" / "wrong_sequence.bin", reply([](pb::Envelope& e) {
          e.set_sequence(2);
          e.mutable_ack();
        }));
  write(dir / "client_reply" / "capabilities.bin", reply([](pb::Envelope& e) {
          auto* c = e.mutable_capabilities();
          c->set_server_name("dem_server");
          c->set_role("dem");
          c->add_contact_models("jkr");
        }));
  return 0;
}
