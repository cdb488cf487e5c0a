// Particles against triangulated walls (DemSetup::surfaces): the same contact as a plane wall on
// a flat mesh, across its edges, vertices and a periodic seam; one contact at a ridge, two in a
// concave corner; rolling down an incline; checkpoints. Every tolerance states its reason.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <string>
#include <vector>

#include "dem/dem.hpp"
#include "dem_test_helpers.hpp"
#include "geometry/mesh.hpp"

namespace {

using dem::DemSetup;
using dem::DemSystem;
using dem::PlaneWall;
using dem::Vec3;
using dem_test::make_particle;

constexpr double kR = 5e-6, kRho = 2500, kL = 100e-6, kFloor = 10e-6;

DemSetup model_setup(const std::string& model) {
  DemSetup s;
  s.domain_lo = Vec3(0, 0, 0);
  s.domain_hi = Vec3(kL, kL, kL);
  s.gravity = Vec3(0, 0, -9.81e3);  // strong, so that the sphere settles within the run
  s.substep = 2e-8;
  s.contact_model = model;
  s.contact.restitution = 0.5;
  s.contact.friction = 0.4;
  if (model == "linear") {
    s.contact.normal_stiffness = 1.0;
  } else {
    s.contact.youngs_modulus = 1e7;
    s.contact.poisson_ratio = 0.3;
  }
  if (model == "jkr") {
    s.contact.surface_energy = 1e-3;
    s.contact.critical_rolling_angle = 0.01;
  }
  return s;
}

// A flat rectangle z = height over [x0, x1] x [y0, y1] in n x n quads, normals +z.
geom::Surface flat_mesh(double x0, double x1, double y0, double y1, double height, int n) {
  std::vector<std::array<Vec3, 3>> soup;
  auto at = [&](int i, int j) { return Vec3(x0 + (x1 - x0) * i / n, y0 + (y1 - y0) * j / n, height); };
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      soup.push_back({at(i, j), at(i + 1, j), at(i + 1, j + 1)});
      soup.push_back({at(i, j), at(i + 1, j + 1), at(i, j + 1)});
    }
  return geom::weld("floor", soup);
}

PlaneWall floor_plane(double height) {
  PlaneWall w;
  w.point = Vec3(0, 0, height);
  w.normal = Vec3::UnitZ();
  return w;
}

struct Trace {
  std::vector<Vec3> force, torque;
  std::vector<std::size_t> contacts;
  std::vector<std::size_t> wall_contact_ids;  // how many ids wall_contact_ids() lists (0 or 1)
};

// A sphere dropped onto the walls from `start`; `push` acts from the start, `pull` replaces it
// after 6000 sub-steps. The contact loads are recorded every 10 sub-steps.
struct Drop {
  Vec3 start, velocity, spin{0, 0, 0}, push{0, 0, 0}, pull{0, 0, 0};
};

Trace run(const DemSetup& setup, const Drop& d) {
  DemSystem sys(setup);
  dem::ParticleInit p = make_particle(0, kR, kRho, d.start, d.velocity);
  p.angular_velocity = d.spin;
  sys.add_particle(p);
  Trace t;
  sys.set_external_loads({d.push}, {Vec3::Zero()});
  for (int k = 0; k < 1000; ++k) {
    if (k == 600) sys.set_external_loads({d.pull}, {Vec3::Zero()});
    sys.advance(10);
    t.force.push_back(sys.particles().contact_force[0]);
    t.torque.push_back(sys.particles().contact_torque[0]);
    t.contacts.push_back(sys.contact_count());
    t.wall_contact_ids.push_back(sys.wall_contact_ids().size());
  }
  return t;
}

// The loads agree to 1e-9 of the largest load of the run (the mesh computes the same distance
// and normal as the plane, up to the rounding of |x - q| at an edge or vertex).
void expect_same_trace(const Trace& mesh, const Trace& plane, const std::string& what) {
  double scale = 0;
  for (const Vec3& f : plane.force) scale = std::max(scale, f.norm());
  double torque_scale = 0;
  for (const Vec3& m : plane.torque) torque_scale = std::max(torque_scale, m.norm());
  ASSERT_GT(scale, 0) << what << ": the sphere never touched the floor";
  ASSERT_EQ(mesh.force.size(), plane.force.size());
  for (std::size_t k = 0; k < plane.force.size(); ++k) {
    ASSERT_LE((mesh.force[k] - plane.force[k]).norm(), 1e-9 * scale) << what << " at record " << k;
    ASSERT_LE((mesh.torque[k] - plane.torque[k]).norm(), 1e-9 * torque_scale + 1e-300) << what << " at record " << k;
    ASSERT_EQ(mesh.contacts[k], plane.contacts[k]) << what << " at record " << k;
    // One particle: it is listed as touching a wall exactly while it has a contact.
    ASSERT_EQ(mesh.wall_contact_ids[k], mesh.contacts[k] > 0 ? 1u : 0u) << what << " at record " << k;
    ASSERT_EQ(plane.wall_contact_ids[k], plane.contacts[k] > 0 ? 1u : 0u) << what << " at record " << k;
  }
}

TEST(DemSurfaces, AFlatMeshGivesThePlaneWallsContactForEachModel) {
  for (const std::string model : {"linear", "hertz-mindlin", "jkr"}) {
    const double weight = dem_test::sphere_mass(kR, kRho) * 9.81e3;
    const double pull = model == "jkr" ? 20 * weight + 1.5 * std::numbers::pi * 1e-3 * kR * 2 : 20 * weight;
    // Starts over the edge x = 50 um of an 8 x 8 mesh and slides across it and a diagonal.
    const Vec3 start(49.5e-6, 41e-6, kFloor + kR + 0.2e-6), velocity(0.05, 0.03, -0.05);
    DemSetup plane = model_setup(model);
    plane.walls.push_back(floor_plane(kFloor));
    DemSetup mesh = model_setup(model);
    mesh.surfaces.push_back(flat_mesh(0, kL, 0, kL, kFloor, 8));
    const Drop d{start, velocity, Vec3(3e3, -2e3, 1e3), Vec3::Zero(), Vec3(0, 0, pull)};
    const Trace a = run(mesh, d);
    const Trace b = run(plane, d);
    expect_same_trace(a, b, model);
    EXPECT_EQ(b.contacts[500], 1u) << model << ": resting on the floor before the pull";
    EXPECT_EQ(b.contacts.back(), 0u) << model << ": pulled off";
  }
}

TEST(DemSurfaces, ExactlyOverAVertexOfAFanTheContactIsOne) {
  // The 4 x 4 mesh has vertices where six triangles meet (50 um, 50 um); a sphere dropped
  // straight onto one touches all six at the vertex.
  const Vec3 start(50e-6, 50e-6, kFloor + kR + 0.1e-6), velocity(0, 0, -0.05);
  DemSetup plane = model_setup("hertz-mindlin");
  plane.walls.push_back(floor_plane(kFloor));
  DemSetup mesh = model_setup("hertz-mindlin");
  mesh.surfaces.push_back(flat_mesh(0, kL, 0, kL, kFloor, 4));
  const Drop d{start, velocity};
  const Trace a = run(mesh, d);
  expect_same_trace(a, run(plane, d), "vertex");
  EXPECT_EQ(a.contacts[500], 1u);
}

TEST(DemSurfaces, TheSpringsCrossAPeriodicSeamOfTheMesh) {
  // Floor spanning the periodic x axis exactly; the sphere slides across x = L.
  const Vec3 start(kL - 1e-6, 30e-6, kFloor + kR + 0.1e-6), velocity(0.1, 0, -0.05);
  DemSetup plane = model_setup("jkr");
  plane.periodic = {true, false, false};
  plane.walls.push_back(floor_plane(kFloor));
  DemSetup mesh = plane;
  mesh.walls.clear();
  mesh.surfaces.push_back(flat_mesh(0, kL, 0, kL, kFloor, 5));
  const Drop d{start, velocity, Vec3(0, 3e3, 0)};
  expect_same_trace(run(mesh, d), run(plane, d), "periodic seam");
}

// An L-shaped surface: floor z = kFloor for x >= xc and a wall x = xc for z >= kFloor, welded
// along their shared edge.
geom::Surface corner_mesh(double xc) {
  const double y0 = 0, y1 = kL;
  const Vec3 a(xc, y0, kFloor), b(xc, y1, kFloor), c(kL, y0, kFloor), d(kL, y1, kFloor);
  const Vec3 e(xc, y0, kL), f(xc, y1, kL);
  // Floor normal +z: (a, c, d), (a, d, b). Wall normal +x: (a, b, f), (a, f, e).
  return geom::weld("corner", {{a, c, d}, {a, d, b}, {a, b, f}, {a, f, e}});
}

TEST(DemSurfaces, InAConcaveCornerTheParticleHasOneContactPerFace) {
  const double xc = 30e-6;
  DemSetup planes = model_setup("linear");
  planes.walls.push_back(floor_plane(kFloor));
  PlaneWall side;
  side.point = Vec3(xc, 0, 0);
  side.normal = Vec3::UnitX();
  planes.walls.push_back(side);
  DemSetup mesh = model_setup("linear");
  mesh.surfaces.push_back(corner_mesh(xc));
  // Thrown into the corner and held there by a push towards the wall, spinning.
  const double weight = dem_test::sphere_mass(kR, kRho) * 9.81e3;
  const Drop d{Vec3(xc + kR + 0.1e-6, 50e-6, kFloor + kR + 0.1e-6), Vec3(-0.05, 0.02, -0.05), Vec3(1e3, 2e3, -3e3),
               Vec3(-5 * weight, 0, 0), Vec3(-5 * weight, 0, 0)};
  const Trace a = run(mesh, d);
  const Trace b = run(planes, d);
  expect_same_trace(a, b, "corner");
  EXPECT_EQ(a.contacts[500], 2u);
}

TEST(DemSurfaces, OnARidgeTheParticleHasOneContact) {
  // Two roof faces rising to a ridge along y at x = 50 um, z = kFloor (slopes of 30 degrees).
  const double xc = 50e-6, drop = 20e-6 * std::tan(std::numbers::pi / 6);
  const Vec3 l0(xc - 20e-6, 0, kFloor - drop), l1(xc - 20e-6, kL, kFloor - drop);
  const Vec3 r0(xc + 20e-6, 0, kFloor - drop), r1(xc + 20e-6, kL, kFloor - drop);
  const Vec3 t0(xc, 0, kFloor), t1(xc, kL, kFloor);
  DemSetup mesh = model_setup("hertz-mindlin");
  mesh.surfaces.push_back(geom::weld("roof", {{l0, t0, t1}, {l0, t1, l1}, {t0, r0, r1}, {t0, r1, t1}}));
  DemSetup plane = model_setup("hertz-mindlin");
  plane.walls.push_back(floor_plane(kFloor));
  // Dropped straight onto the ridge line: the edge contact is the plane's at the ridge.
  const Drop d{Vec3(xc, 50e-6, kFloor + kR + 0.05e-6), Vec3(0, 0, -0.05)};
  const Trace a = run(mesh, d);
  const Trace b = run(plane, d);
  expect_same_trace(a, b, "ridge");
  EXPECT_EQ(a.contacts[500], 1u);
}

TEST(DemSurfaces, ASphereRollsDownAMeshInclineAtFiveSeventhsOfGSinTheta) {
  // Hertz-Mindlin (no rolling resistance), friction above 2/7 tan(theta): rolling without
  // slipping, a = 5/7 g sin(theta) for a solid sphere.
  const double theta = 20.0 * std::numbers::pi / 180, g = 98.1;  // rolls 17 um in the run
  DemSetup s = model_setup("hertz-mindlin");
  s.domain_hi = Vec3(400e-6, 100e-6, 400e-6);
  s.gravity = Vec3(0, 0, -g);
  s.contact.friction = 0.5;
  const double top = 300e-6;
  auto z_at = [&](double x) { return top - x * std::tan(theta); };
  std::vector<std::array<Vec3, 3>> soup;
  const int n = 12;
  for (int i = 0; i < n; ++i) {
    const double xa = 400e-6 * i / n, xb = 400e-6 * (i + 1) / n;
    const Vec3 a(xa, 0, z_at(xa)), b(xb, 0, z_at(xb)), c(xb, 100e-6, z_at(xb)), d(xa, 100e-6, z_at(xa));
    soup.push_back({a, b, c});
    soup.push_back({a, c, d});
  }
  s.surfaces.push_back(geom::weld("incline", soup));
  const Vec3 normal(std::sin(theta), 0, std::cos(theta)), down(std::cos(theta), 0, -std::sin(theta));
  const double x0 = 40e-6;
  DemSystem sys(s);
  sys.add_particle(make_particle(0, kR, kRho, Vec3(x0, 50e-6, z_at(x0)) + kR * normal));
  sys.advance(20000);  // settle the normal bounce (4e-4 s)
  const double v1 = sys.particles().velocity[0].dot(down);
  const double t = 40000 * s.substep;
  sys.advance(40000);
  const double v2 = sys.particles().velocity[0].dot(down);
  const double a = (v2 - v1) / t, expected = 5.0 / 7.0 * g * std::sin(theta);
  EXPECT_EQ(sys.contact_count(), 1u);
  // 1 %: the bound; the elastic tangential spring and the residual normal oscillation
  // perturb the mean acceleration by far less over 40 000 sub-steps.
  EXPECT_NEAR(a, expected, 0.01 * expected);
}

TEST(DemSurfaces, ACheckpointCarriesTheSurfaceContacts) {
  DemSetup s = model_setup("jkr");
  s.surfaces.push_back(flat_mesh(0, kL, 0, kL, kFloor, 8));
  dem::ParticleInit p = make_particle(7, kR, kRho, Vec3(49.5e-6, 41e-6, kFloor + kR + 0.2e-6), Vec3(0.05, 0.03, -0.05));
  p.angular_velocity = Vec3(3e3, -2e3, 1e3);
  DemSystem reference(s);
  reference.add_particle(p);
  reference.advance(6000);
  // Restored at four points along the slide across the mesh's edges, each continues bit for bit
  // (its Verlet list and candidates are built anew at the restore, the reference's were not).
  for (const int at : {1000, 2500, 3700, 5200}) {
    DemSystem a(s);
    a.add_particle(p);
    a.advance(at);
    const dem::DemState state = a.state();
    ASSERT_EQ(state.surface_contacts.size(), 1u) << at;
    DemSystem b(s);
    b.add_particle(p);
    b.restore(state);
    b.advance(6000 - at);
    EXPECT_EQ(b.particles().position[0], reference.particles().position[0]) << at;
    EXPECT_EQ(b.particles().angular_velocity[0], reference.particles().angular_velocity[0]) << at;
    EXPECT_EQ(b.particles().contact_force[0], reference.particles().contact_force[0]) << at;
  }
  DemSystem b(s);
  b.add_particle(p);
  dem::DemState bad = reference.state();
  ASSERT_EQ(bad.surface_contacts.size(), 1u);
  bad.surface_contacts[0].surface = 3;
  dem_test::expect_invalid([&] { b.restore(bad); }, "names surface 3 of 1");
}

TEST(DemSurfaces, ABadSurfaceIsRefusedNamingItAndTheTriangle) {
  DemSetup s = model_setup("linear");
  geom::Surface floor = flat_mesh(0, kL, 0, kL, kFloor, 2);
  floor.triangles[3] = {0, 0, 1};
  s.surfaces.push_back(floor);
  dem_test::expect_invalid([&] { DemSystem sys(s); }, "surfaces[0] ('floor'): triangle 3: degenerate");
  s.surfaces[0] = flat_mesh(0, kL, 0, kL, kFloor, 2);
  s.surfaces[0].surface_energy = 1e-3;
  dem_test::expect_invalid([&] { DemSystem sys(s); }, "surfaces[0] ('floor'): surface_energy > 0 needs an adhesive");
}

}  // namespace
