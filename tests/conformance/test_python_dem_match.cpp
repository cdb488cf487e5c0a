// The Python DEM server (examples/python_dem/dem_server.py) against the C++ dem_server's `linear`
// model: both processes get identical set-up and advance messages through lbmdem::Client, and
// their particle states must agree to 1e-9 (relative) after every coupling step, 1000 sub-steps
// in all. The scene exercises what the linear model does: an oblique pair collision with spin,
// a sliding wall contact (Coulomb limit, tangential history), a pair touching across the
// periodic boundary, a particle wrapping through it, a fixed particle hit by a free one, gravity
// and constant external loads.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <memory>
#include <string>

#include "dem_process.hpp"

namespace {

using namespace conformance;

constexpr int kSubstepsPerStep = 50;
constexpr int kSteps = 20;  // 1000 sub-steps
constexpr double kTolerance = 1e-9;

struct Server {
  DemProcess process;
  std::string endpoint, socket_path, log_path;
  std::unique_ptr<lbmdem::Client> client;

  void start(const std::string& name, const std::string& command) {
    const std::string stem = private_stem(name);
    endpoint = "ipc://" + stem + ".sock";
    socket_path = stem + ".sock";
    log_path = stem + ".log";
    process.start(command, endpoint, log_path);
    client = std::make_unique<lbmdem::Client>(lbmdem::process_context(), name, endpoint, 20000ms,
                                              [this] { process.check_alive(); });
  }
  ~Server() {
    client.reset();
    process.stop();
    if (!socket_path.empty()) std::remove(socket_path.c_str());
    if (!log_path.empty()) std::remove(log_path.c_str());
  }
};

pb::Envelope scene() {
  pb::Envelope env;
  auto* s = env.mutable_setup()->mutable_dem();
  for (double v : {0.0, 0.0, 0.0}) s->add_domain_lo(v);
  for (double v : {0.01, 0.01, 0.01}) s->add_domain_hi(v);
  s->set_periodic_x(true);
  s->set_periodic_y(true);
  for (double v : {0.0, 0.0, -9.81}) s->add_gravity(v);
  s->set_fluid_density(1000.0);  // buoyancy
  s->set_substep(1e-6);          // t_c = sqrt(m / k_N) = 36 us for the 0.5 mm spheres
  s->set_substeps_per_step(kSubstepsPerStep);
  s->set_contact_model("linear");
  s->set_normal_stiffness(1000.0);
  s->set_tangential_stiffness(0.0);  // 2/7 k_N
  s->set_restitution(0.5);
  s->set_friction(0.4);
  auto* floor = s->add_walls();  // z = 0
  for (double v : {0.0, 0.0, 0.0}) floor->add_point(v);
  for (double v : {0.0, 0.0, 1.0}) floor->add_normal(v);
  auto* roof = s->add_walls();  // z = 10 mm, given with a non-unit normal
  for (double v : {0.0, 0.0, 0.01}) roof->add_point(v);
  for (double v : {0.0, 0.0, -2.0}) roof->add_normal(v);
  // 1: sliding onto the floor, spinning (friction at the Coulomb limit, then sticking).
  add_particle(*s, 1, 5e-4, 2500, {5e-3, 5e-3, 5.5e-4}, {0.2, 0.05, -0.3}, {10, 0, 5});
  // 2, 3: oblique collision of unequal spheres with spin (twist turns the tangential spring).
  add_particle(*s, 2, 5e-4, 2500, {3e-3, 3e-3, 3e-3}, {0.3, 0.1, 0}, {0, 20, 40});
  add_particle(*s, 3, 6e-4, 2000, {4.2e-3, 3.3e-3, 3e-3}, {-0.2, 0, 0.05}, {-30, 0, 0});
  // 4, 5: touch across the periodic boundary in x (4 near x = hi, 5 near x = lo).
  add_particle(*s, 4, 4e-4, 2500, {9.7e-3, 6e-3, 6e-3}, {0.3, 0, 0}, {0, 0, 15});
  add_particle(*s, 5, 4e-4, 2500, {6e-4, 6.1e-3, 6e-3}, {-0.3, 0.02, 0});
  // 6: wraps through y = hi, then rises into the roof.
  add_particle(*s, 6, 5e-4, 2500, {5e-3, 9.9e-3, 9.3e-3}, {0, 0.5, 0.4}, {5, 5, 5});
  // 7 fixed, 8 falls onto it off-centre.
  add_particle(*s, 7, 5e-4, 2500, {8e-3, 2e-3, 2e-3}, {0, 0, 0}, {0, 0, 0}, 1);
  add_particle(*s, 8, 5e-4, 2500, {8.1e-3, 2e-3, 3.1e-3}, {0.05, 0, -0.3}, {0, 30, 0});
  // 9: pressed down by a strong load, it bounces on the floor again and again, sliding and
  // spinning: each new wall contact starts with a fresh tangential spring.
  add_particle(*s, 9, 5e-4, 2500, {2e-3, 8e-3, 5.3e-4}, {0.1, 0, -0.1}, {0, -50, 0});
  return env;
}

pb::Envelope advance(std::int64_t step, const pb::Envelope& setup) {
  pb::Envelope env;
  env.set_step(step);
  auto* a = env.mutable_advance();
  a->set_steps(1);
  a->set_substeps(kSubstepsPerStep);
  set_bool_if_present(*a, "contacts", true);  // and the contact pairs, where the protocol has them
  const auto& ids = setup.setup().dem().particles().id();
  auto* loads = a->mutable_loads();
  for (int i = 0; i < ids.size(); ++i) {  // small constant loads, like a fluid's
    loads->add_id(ids[i]);
    const bool pressed = ids[i] == 9;  // about 1000 g
    for (int k = 0; k < 3; ++k) loads->add_force(pressed && k == 2 ? -1.5e-3 : 1e-7 * (k + 1) * ((i % 2) ? 1 : -1));
    for (int k = 0; k < 3; ++k) loads->add_torque(1e-11 * (i + 1) * (k == 2 ? 1 : 0));
  }
  return env;
}

double norm3(const google::protobuf::RepeatedField<double>& v, int i) {
  return std::sqrt(v[3 * i] * v[3 * i] + v[3 * i + 1] * v[3 * i + 1] + v[3 * i + 2] * v[3 * i + 2]);
}

// max_i |a_i - b_i| / max_i |b_i| over the 3-vectors of one quantity (b: the C++ reference).
double relative_deviation(const google::protobuf::RepeatedField<double>& a,
                          const google::protobuf::RepeatedField<double>& b) {
  const int n = b.size() / 3;
  double diff = 0, scale = 0;
  for (int i = 0; i < n; ++i) {
    const double dx = a[3 * i] - b[3 * i], dy = a[3 * i + 1] - b[3 * i + 1], dz = a[3 * i + 2] - b[3 * i + 2];
    diff = std::max(diff, std::sqrt(dx * dx + dy * dy + dz * dz));
    scale = std::max(scale, norm3(b, i));
  }
  return scale > 0 ? diff / scale : diff;
}

TEST(PythonDemMatchesLinear, TrajectoriesAgreeAfter1000Substeps) {
  const std::string python = LBMDEM_PYTHON;
  if (python.empty()) GTEST_SKIP() << "no Python 3 with pyzmq and protobuf was found at configure time";
  Server cpp, py;
  cpp.start("cpp", std::string(LBMDEM_BINARY_DIR) + "/dem_server --contact linear --bind {endpoint}");
  py.start("python", python + " examples/python_dem/dem_server.py --bind {endpoint} --proto-dir " + LBMDEM_BINARY_DIR +
                         "/python");
  pb::Envelope hello;
  hello.mutable_hello()->set_client_name("python_dem_match");
  ASSERT_EQ(cpp.client->request(hello).capabilities().role(), "dem");
  ASSERT_EQ(py.client->request(hello).capabilities().role(), "dem");

  const pb::Envelope setup = scene();
  ASSERT_TRUE(cpp.client->request(setup).has_ack());
  ASSERT_TRUE(py.client->request(setup).has_ack());

  double max_dev[3] = {0, 0, 0};
  pb::ParticleStates last_cpp, last_py;
  double max_overlap = 0;
  int contact_pair_steps = 0;  // steps that ended with particle-particle contacts
  for (std::int64_t step = 1; step <= kSteps; ++step) {
    const pb::Envelope request = advance(step, setup);
    const pb::Envelope rc = cpp.client->request(request);
    const pb::Envelope rp = py.client->request(request);
    ASSERT_EQ(rp.advanced().step(), step);
    ASSERT_EQ(rp.advanced().clock_substeps(), rc.advanced().clock_substeps());
    const auto& c = rc.advanced().particles();
    const auto& p = rp.advanced().particles();
    ASSERT_EQ(p.id_size(), c.id_size());
    ASSERT_EQ(p.position_size(), c.position_size());
    ASSERT_EQ(p.velocity_size(), c.velocity_size());
    ASSERT_EQ(p.angular_velocity_size(), c.angular_velocity_size());
    const double dev[3] = {relative_deviation(p.position(), c.position()),
                           relative_deviation(p.velocity(), c.velocity()),
                           relative_deviation(p.angular_velocity(), c.angular_velocity())};
    for (int q = 0; q < 3; ++q) max_dev[q] = std::max(max_dev[q], dev[q]);
    EXPECT_LE(dev[0], kTolerance) << "positions at step " << step;
    EXPECT_LE(dev[1], kTolerance) << "velocities at step " << step;
    EXPECT_LE(dev[2], kTolerance) << "angular velocities at step " << step;
    EXPECT_NEAR(rp.advanced().health().kinetic_energy(), rc.advanced().health().kinetic_energy(),
                kTolerance * rc.advanced().health().kinetic_energy());
    max_overlap = std::max(max_overlap, rc.advanced().health().max_overlap_ratio());
    const auto pairs_cpp = repeated_int64(rc.advanced(), "contact_pairs");
    EXPECT_EQ(repeated_int64(rp.advanced(), "contact_pairs"), pairs_cpp) << "contact pairs at step " << step;
    contact_pair_steps += pairs_cpp.empty() ? 0 : 1;
    last_cpp = c;
    last_py = p;
  }
  // Worst per-particle relative deviation at the end (informative).
  double worst_particle = 0;
  for (int i = 0; i < last_cpp.id_size(); ++i) {
    const std::pair<const google::protobuf::RepeatedField<double>*, const google::protobuf::RepeatedField<double>*>
        fields[3] = {{&last_py.position(), &last_cpp.position()},
                     {&last_py.velocity(), &last_cpp.velocity()},
                     {&last_py.angular_velocity(), &last_cpp.angular_velocity()}};
    for (const auto& [pa, pb_] : fields) {
      const auto& a = *pa;
      const auto& b = *pb_;
      const double ref = norm3(b, i);
      if (ref == 0) continue;
      double d2 = 0;
      for (int k = 0; k < 3; ++k) d2 += (a[3 * i + k] - b[3 * i + k]) * (a[3 * i + k] - b[3 * i + k]);
      worst_particle = std::max(worst_particle, std::sqrt(d2) / ref);
    }
  }
  std::cout << "python_dem vs dem_server (linear), " << kSteps * kSubstepsPerStep
            << " sub-steps: max relative deviation position " << max_dev[0] << ", velocity " << max_dev[1]
            << ", angular velocity " << max_dev[2] << "; worst per-particle " << worst_particle
            << "; max overlap ratio " << max_overlap << "; steps ending in pair contact " << contact_pair_steps << "\n";
  RecordProperty("max_relative_deviation_position", std::to_string(max_dev[0]));
  RecordProperty("max_relative_deviation_velocity", std::to_string(max_dev[1]));
  RecordProperty("max_relative_deviation_angular_velocity", std::to_string(max_dev[2]));

  // The scene did what it is for (in the C++ reference): contacts happened everywhere.
  const auto& c = last_cpp;
  const pb::Envelope& s = setup;
  const auto& p0 = s.setup().dem().particles();
  auto moved = [&](int i, int k) { return c.velocity(3 * i + k) - p0.velocity(3 * i + k); };
  EXPECT_GT(c.velocity(3 * 0 + 2), 0) << "particle 1 bounced off the floor";
  EXPECT_GT(std::abs(c.angular_velocity(3 * 0 + 0) - 10), 1) << "floor friction changed particle 1's spin";
  EXPECT_LT(moved(1, 0), -0.1) << "particles 2 and 3 collided";
  EXPECT_LT(c.velocity(3 * 3 + 0), 0.2) << "particles 4 and 5 collided across x = hi";
  EXPECT_GT(c.velocity(3 * 4 + 0), -0.2) << "particles 4 and 5 collided across x = hi";
  EXPECT_LT(c.position(3 * 5 + 1), 5e-3) << "particle 6 wrapped through y = hi";
  EXPECT_LT(c.velocity(3 * 5 + 2), 0) << "particle 6 bounced off the roof";
  EXPECT_EQ(c.velocity(3 * 6 + 2), 0) << "particle 7 is fixed";
  EXPECT_GT(c.velocity(3 * 7 + 2), 0) << "particle 8 bounced off the fixed particle 7";
  EXPECT_LT(c.position(3 * 8 + 2), 1e-3) << "particle 9 stays near the floor";
  EXPECT_GT(max_overlap, 0.005);
  EXPECT_LT(max_overlap, 0.5);

  pb::Envelope shutdown;
  shutdown.mutable_shutdown();
  EXPECT_TRUE(cpp.client->request(shutdown).has_ack());
  EXPECT_TRUE(py.client->request(shutdown).has_ack());
  EXPECT_EQ(cpp.process.wait_exit(5000ms), 0);
  EXPECT_EQ(py.process.wait_exit(5000ms), 0);
}

}  // namespace
