// DEM benchmark: particle sub-steps per second per core for a suspension of equal spheres in a
// periodic box (random non-overlapping initial positions, random velocities, no gravity, so
// the contact count stays at the level the solid fraction sets), 1k / 10k / 100k particles at
// 1 % and 10 % solid fraction, for each contact model. The cost per particle sub-step must not
// grow with N (Verlet list built from linked cells): the "vs N=1k" columns compare with the 1k
// figure, for particles stored in random order and in cell order (memory locality).
// A second table: 100 particles resting on the floor of a slot (the paper's channel aperture,
// 20 um), its two walls as planes and as triangulated surfaces of 10 000 triangles: the cost of
// the triangle contacts per particle sub-step.
// Usage: bench_dem [--quick] [--model NAME]...   (default models: every model this build has)
#include <chrono>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <algorithm>
#include <random>
#include <string>
#include <vector>

#include "dem/dem.hpp"
#include "geometry/mesh.hpp"

namespace {

struct Row {
  double substeps_per_second = 0;
  double contacts_per_particle = 0;
};

// The contact model with the paper's Table 4 material (linear: k_N = 1 N/m; the others E, nu
// and, for JKR, 3 mJ/m^2) and a step of 1/25 of sqrt(m / k_N), k_N = (4/3) E* a0 for those.
void set_material(dem::DemSetup& s, const std::string& model, double r, double rho) {
  const double m = rho * 4.0 / 3.0 * std::numbers::pi * r * r * r;
  s.contact_model = model;
  s.contact.restitution = 0.6;
  s.contact.friction = 0.3;
  double k_n = 1.0;  // N/m (linear)
  if (model == "linear") {
    s.contact.normal_stiffness = k_n;
  } else {
    s.contact.youngs_modulus = 0.99e9;
    s.contact.poisson_ratio = 0.31;
    s.contact.surface_energy = model == "jkr" ? 3e-3 : 0.0;
    const double e_star = 0.99e9 / (2 * (1 - 0.31 * 0.31)), r_star = r / 2;
    const double a0 = std::cbrt(9 * std::numbers::pi * 3e-3 * r_star * r_star / e_star);
    k_n = 4.0 / 3.0 * e_star * a0;
  }
  s.substep = std::sqrt(m / k_n) / 25;
}

Row measure(const std::string& model, int n, double phi, bool quick, bool cell_order) {
  const double r = 2.5e-6, rho = 1400;  // 5 um coal particles (the paper's Table 4)
  const double box = std::cbrt(n * (4.0 / 3.0) * std::numbers::pi * r * r * r / phi);
  dem::DemSetup s;
  s.domain_lo = {0, 0, 0};
  s.domain_hi = {box, box, box};
  s.periodic = {true, true, true};
  set_material(s, model, r, rho);
  dem::DemSystem sys(s);
  std::mt19937_64 rng(42);
  std::uniform_real_distribution<double> u(0, box), uv(-1, 1);
  // Random sequential placement on a coarse grid of candidate sites (no overlap).
  const int per_axis = std::max(1, int(box / (2.0 * r)));
  std::vector<int> sites(std::size_t(per_axis) * per_axis * per_axis);
  for (std::size_t i = 0; i < sites.size(); ++i) sites[i] = int(i);
  std::shuffle(sites.begin(), sites.end(), rng);
  // cell_order: the chosen sites are added in the order of their linear index (z, y, x), so that
  // particles near in space are near in memory; otherwise in random order (the worst case).
  if (cell_order) std::sort(sites.begin(), sites.begin() + std::min<std::ptrdiff_t>(n, std::ptrdiff_t(sites.size())));
  const double h = box / per_axis;
  // m/s: random speeds that bring neighbours into contact within the run (a shearing
  // suspension); adhesive pairs stay bonded, so the contact count grows with time.
  const double speed = 0.02;
  for (int i = 0; i < n && i < int(sites.size()); ++i) {
    const int c = sites[std::size_t(i)];
    dem::ParticleInit p;
    p.id = i;
    p.radius = r;
    p.density = rho;
    p.position = {(c % per_axis + 0.5) * h, (c / per_axis % per_axis + 0.5) * h, (c / per_axis / per_axis + 0.5) * h};
    p.velocity = {speed * uv(rng), speed * uv(rng), speed * uv(rng)};
    sys.add_particle(p);
  }
  sys.advance(quick ? 100 : 2000);  // warm-up: contacts form, history and cell lists allocated
  const int substeps = quick ? 100 : std::max(100, int(2e7 / n));
  const auto t0 = std::chrono::steady_clock::now();
  sys.advance(substeps);
  const double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return {double(n) * substeps / sec, double(sys.contact_count()) / n};
}

// A flat wall z = height over the box's x-y extent as n x n quads (2 n^2 triangles), normal +z
// (or -z when `down`).
geom::Surface wall_mesh(double lx, double ly, double height, int n, bool down) {
  std::vector<std::array<geom::Vec3, 3>> soup;
  auto at = [&](int i, int j) { return geom::Vec3(lx * i / n, ly * j / n, height); };
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      const geom::Vec3 a = at(i, j), b = at(i + 1, j), c = at(i + 1, j + 1), d = at(i, j + 1);
      if (down) {
        soup.push_back({a, c, b});
        soup.push_back({a, d, c});
      } else {
        soup.push_back({a, b, c});
        soup.push_back({a, c, d});
      }
    }
  return geom::weld(down ? "top" : "floor", soup);
}

// Sub-steps per second of 100 JKR particles on the floor of a 130 x 30 x 20 um slot, periodic
// in x and y, with the walls as planes or as meshes.
double slot_rate(const std::string& model, bool mesh, bool quick) {
  const double r = 2.5e-6, rho = 1400, lx = 130e-6, ly = 30e-6, lz = 20e-6;
  dem::DemSetup s;
  s.domain_lo = {0, 0, 0};
  s.domain_hi = {lx, ly, lz};
  s.periodic = {true, true, false};
  s.gravity = {0, 0, -9.81e3};  // settles the bed onto the floor within the warm-up
  set_material(s, model, r, rho);
  if (mesh) {  // 2 x 5000 triangles
    s.surfaces.push_back(wall_mesh(lx, ly, 0, 50, false));
    s.surfaces.push_back(wall_mesh(lx, ly, lz, 50, true));
  } else {
    dem::PlaneWall floor, top;
    floor.normal = {0, 0, 1};
    top.point = {0, 0, lz};
    top.normal = {0, 0, -1};
    s.walls = {floor, top};
  }
  dem::DemSystem sys(s);
  // 100 particles on a 20 x 5 grid one layer above the floor.
  for (int i = 0; i < 100; ++i) {
    dem::ParticleInit p;
    p.id = i;
    p.radius = r;
    p.density = rho;
    p.position = {(i % 20 + 0.5) * lx / 20, (i / 20 + 0.5) * ly / 5, r * 1.02};
    sys.add_particle(p);
  }
  sys.advance(quick ? 2000 : 20000);
  const int substeps = quick ? 20000 : 200000;
  const auto t0 = std::chrono::steady_clock::now();
  sys.advance(substeps);
  const double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return 100.0 * substeps / sec;
}

}  // namespace

int main(int argc, char** argv) {
  bool quick = false;
  std::vector<std::string> models;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--quick")
      quick = true;
    else if (a == "--model" && i + 1 < argc)
      models.push_back(argv[++i]);
    else {
      std::fprintf(stderr, "usage: %s [--quick] [--model NAME]...\n", argv[0]);
      return 2;
    }
  }
  if (models.empty())
    for (const auto& m : dem::DemSystem::available_contact_models()) models.push_back(m.name);
  std::printf("DEM particle sub-steps per second, one core (serial force loop)\n");
  std::printf("%-8s %8s %6s %16s %14s %12s %18s %12s\n", "model", "N", "phi", "sub-steps/s", "contacts/part", "vs N=1k",
              "cell-ordered: s/s", "vs N=1k");
  for (const auto& model : models)
    for (double phi : {0.01, 0.10}) {
      double base = 0, base_ordered = 0;
      for (int n : {1000, 10000, 100000}) {
        if (quick && n > 10000) continue;
        const Row row = measure(model, n, phi, quick, false);
        const Row ordered = measure(model, n, phi, quick, true);
        if (n == 1000) base = row.substeps_per_second, base_ordered = ordered.substeps_per_second;
        std::printf("%-8s %8d %6.2f %16.3e %14.3f %11.2f %18.3e %11.2f\n", model.c_str(), n, phi,
                    row.substeps_per_second, row.contacts_per_particle, row.substeps_per_second / base,
                    ordered.substeps_per_second, ordered.substeps_per_second / base_ordered);
        std::fflush(stdout);
      }
    }
  std::printf("\n100 particles on the floor of a 20 um slot: walls as 2 planes and as 2 x 5000 triangles\n");
  std::printf("%-14s %16s %16s %10s\n", "model", "planes: s/s", "mesh: s/s", "mesh cost");
  for (const auto& model : models) {
    const double planes = slot_rate(model, false, quick), mesh = slot_rate(model, true, quick);
    std::printf("%-14s %16.3e %16.3e %9.0f%%\n", model.c_str(), planes, mesh, 100 * (planes / mesh - 1));
    std::fflush(stdout);
  }
  return 0;
}
