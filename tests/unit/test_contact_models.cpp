// Tests of the contact model table (dem_server/src/contact_models.hpp), the Hertz-Mindlin model
// (hertz_mindlin_contact.hpp), parameter validation of all models, and what the sub-step loop
// must not do (allocate) or lose (bit-identical copies) with the new models.
// Every tolerance states why it has its size.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <new>
#include <numbers>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "contact_models.hpp"
#include "dem/dem.hpp"
#include "dem_test_helpers.hpp"

// Counts heap allocations while `g_counting` is set (global operator new replaced for this test
// binary; it only counts, then allocates as usual).
namespace {
std::atomic<bool> g_counting{false};
std::atomic<long> g_allocations{0};
}  // namespace

namespace {
// Out of line so that the compiler does not pair the malloc in operator new with the frees in
// the operators delete it inlines elsewhere (-Wmismatched-new-delete).
[[gnu::noinline]] void* allocate(std::size_t size) {
  if (g_counting.load(std::memory_order_relaxed)) g_allocations.fetch_add(1);
  if (void* p = std::malloc(size == 0 ? 1 : size)) return p;
  throw std::bad_alloc();
}
[[gnu::noinline]] void release(void* p) noexcept { std::free(p); }
}  // namespace

void* operator new(std::size_t size) { return allocate(size); }
void* operator new[](std::size_t size) { return allocate(size); }
void operator delete(void* p) noexcept { release(p); }
void operator delete[](void* p) noexcept { release(p); }
void operator delete(void* p, std::size_t) noexcept { release(p); }
void operator delete[](void* p, std::size_t) noexcept { release(p); }

namespace {

using dem::ContactHistory;
using dem::ContactKinematics;
using dem::DemSetup;
using dem::DemSystem;
using dem::HertzMindlin;
using dem::ParticleInit;
using dem::PlaneWall;
using dem::Vec3;

constexpr double kPi = std::numbers::pi;

using dem_test::make_particle;
using dem_test::sphere_mass;

PlaneWall floor_wall() {
  PlaneWall w;
  w.point = Vec3(0, 0, 0);
  w.normal = Vec3(0, 0, 1);
  return w;
}

using dem_test::expect_invalid;

// ---------------------------------------------------------------------------------------------
// The table

// The one declaration of the parameters (dem/contact_params.hpp): defaults, the checks and the
// contact time of the step limit against the closed forms.
TEST(ContactParams, DefaultsAreTheDeclaredOnes) {
  const dem::ContactParams c;
  for (const dem::ContactParamInfo& p : dem::kContactParams) {
    if (!p.member) continue;
    EXPECT_EQ(c.*p.member, p.default_value.value_or(0.0)) << p.name;
  }
  EXPECT_EQ(c.restitution, 0.5);
  EXPECT_EQ(c.friction, 0.5);
  EXPECT_EQ(c.poisson_ratio, 0.3);
  EXPECT_EQ(c.critical_rolling_angle, 0.01);
  EXPECT_EQ(dem::contact_parameter("poisson_ratio").range.text(""), "in (-1, 0.5]");
  EXPECT_EQ(dem::contact_parameter("normal_stiffness").range.text("N/m"), "> 0 N/m");
  EXPECT_EQ(dem::contact_parameter("tangential_stiffness").held_text(), ">= 0 N/m, 0 selecting 2/7 normal_stiffness");
  EXPECT_EQ(dem::contact_model_list(), "linear, hertz-mindlin or jkr");
  const std::string help = dem::contact_models_help();
  for (const dem::ContactParamInfo& p : dem::kContactParams)
    EXPECT_NE(help.find(std::string(p.name)), std::string::npos) << p.name;
  // Each model reads the parameters its from_params checks: one out of range is named.
  for (std::string_view model : dem::kContactModelNames)
    for (const dem::ContactParamInfo& p : dem::kContactParams) {
      if (!p.member || !p.read_by(model)) continue;
      dem::ContactParams bad;
      bad.normal_stiffness = 1e3;
      bad.youngs_modulus = 1e9;
      bad.*p.member = -2;
      expect_invalid([&] { dem::make_contact_model(model, bad); }, "contact." + std::string(p.name) + " must be");
    }
}

// The contact time of the step limit (dem::ContactLaw), each model against its closed form: the
// duration of a binary collision of the case at its impact speed.
TEST(ContactParams, ContactTimeOfEachModel) {
  const double m = 1e-9, r = 1e-4;
  dem::ContactParams c;
  c.normal_stiffness = 10;
  c.restitution = 0.5;  // zeta = 0.255: the spring sets it
  const dem::ContactCase pair{m / 2, r / 2, 0, 0.1}, wall{m, r, 0, 0.1};
  // Linear: the half period pi sqrt(m*/k_N), whatever the speed.
  dem::ContactTime t = dem::ContactLaw("linear", c).contact_time(pair);
  EXPECT_EQ(t.basis, dem::ContactTimeBasis::kSpring);
  EXPECT_DOUBLE_EQ(t.seconds, kPi * std::sqrt(m / 2 / 10));
  EXPECT_DOUBLE_EQ(t.peak_overlap, 0.1 * std::sqrt(m / 2 / 10));  // v / omega
  EXPECT_DOUBLE_EQ(dem::ContactLaw("linear", c).contact_time(wall).seconds, kPi * std::sqrt(m / 10));
  // A dashpot above half the critical damping (e = 0.1: zeta = 1.243) ends the contact sooner:
  // pi m*/eta_N = pi sqrt(m*/k_N) / (2 zeta).
  c.restitution = 0.1;
  t = dem::ContactLaw("linear", c).contact_time(pair);
  EXPECT_EQ(t.basis, dem::ContactTimeBasis::kDamping);
  EXPECT_DOUBLE_EQ(t.seconds, kPi * std::sqrt(m / 2 / 10) / (2 * dem::clamped_damping_ratio(0.1)));
  // Hertz: 2.8683 (m*^2 / (R* E*^2 v))^(1/5) at the impact speed, the constant
  // 2 B(2/5, 1/2) / 5 (15/16)^(2/5); its largest overlap (15 m* v^2 / (16 E* sqrt(R*)))^(2/5); both
  // to round-off.
  const double hertz = 2 * std::tgamma(0.4) * std::tgamma(0.5) / std::tgamma(0.9) / 2.5 * std::pow(15.0 / 16, 0.4);
  c.youngs_modulus = 1e7;
  c.poisson_ratio = 0.25;
  const double e_star = 1e7 / (2 * (1 - 0.25 * 0.25));
  t = dem::ContactLaw("hertz-mindlin", c).contact_time(pair);
  EXPECT_EQ(t.basis, dem::ContactTimeBasis::kImpact);
  EXPECT_NEAR(t.seconds, hertz * std::pow((m / 2) * (m / 2) / ((r / 2) * e_star * e_star * 0.1), 0.2),
              1e-12 * t.seconds);
  EXPECT_NEAR(t.peak_overlap, std::pow(15 * (m / 2) * 0.01 / (16 * e_star * std::sqrt(r / 2)), 0.4),
              1e-12 * t.peak_overlap);
  // Twice as fast: 2^(-1/5) as long.
  EXPECT_NEAR(dem::ContactLaw("hertz-mindlin", c).contact_time({m / 2, r / 2, 0, 0.2}).seconds,
              t.seconds * std::pow(2.0, -0.2), 1e-12 * t.seconds);
  // No impact speed: the half period at the stiffness (4/3) E* a of an overlap of 1 % of R*.
  t = dem::ContactLaw("hertz-mindlin", c).contact_time({m / 2, r / 2, 0, 0});
  EXPECT_EQ(t.basis, dem::ContactTimeBasis::kNoSpeed);
  EXPECT_DOUBLE_EQ(t.seconds, kPi * std::sqrt(m / 2 / (4.0 / 3.0 * e_star * 0.1 * r / 2)));
  // JKR without adhesion: Hertz's.
  EXPECT_DOUBLE_EQ(dem::ContactLaw("jkr", c).contact_time(pair).seconds,
                   dem::ContactLaw("hertz-mindlin", c).contact_time(pair).seconds);
  // JKR with adhesion: no longer than the half period at k0 = (4/3) E* a0, a0 = (9 pi gamma R*^2 / E*)^(1/3),
  // however slowly the particles meet.
  c.surface_energy = 1.0;
  const double a0 = std::cbrt(9 * kPi * 1.0 * (r / 2) * (r / 2) / e_star);
  t = dem::ContactLaw("jkr", c).contact_time({m / 2, r / 2, 1.0, 1e-6});
  EXPECT_EQ(t.basis, dem::ContactTimeBasis::kAdhesion);
  EXPECT_DOUBLE_EQ(t.seconds, kPi * std::sqrt(m / 2 / (4.0 / 3.0 * e_star * a0)));
  EXPECT_DOUBLE_EQ(t.zero_load_radius, a0);
  // ... and Hertz's where the impact is the harder.
  t = dem::ContactLaw("jkr", c).contact_time({m / 2, r / 2, 1.0, 100});
  EXPECT_EQ(t.basis, dem::ContactTimeBasis::kImpact);
  EXPECT_EQ(dem::largest_stable_substep(1.0), 0.2);
  EXPECT_EQ(dem::largest_accurate_substep(1.0), 0.05);
}

// What a model derives from its parameters must be finite (class 1 of issue 24): the effective
// moduli of E near the largest double with nu near -1, the linear damping ratio of a restitution
// too small to invert; refused as the parameter, by the scene check and by make_contact_model.
TEST(ContactParams, DerivedConstantsOutOfRangeAreRefusedNamingTheParameter) {
  dem::ContactParams c;
  c.youngs_modulus = 1e300;
  c.poisson_ratio = -0.9999999999999999;
  auto problem = dem::contact_params_problem("hertz-mindlin", c);
  ASSERT_TRUE(problem);
  EXPECT_EQ(problem->field, "youngs_modulus");
  EXPECT_NE(problem->what.find("E* = inf Pa"), std::string::npos) << problem->what;
  expect_invalid([&] { dem::make_contact_model("jkr", c); }, "contact.youngs_modulus of 1e+300 Pa");
  c.youngs_modulus = 1e9;
  EXPECT_FALSE(dem::contact_params_problem("hertz-mindlin", c));
  c.normal_stiffness = 10;
  for (const double e : {1e-12, 1e-6, 0.5, 1.0}) {
    c.restitution = e;
    EXPECT_FALSE(dem::contact_params_problem("linear", c)) << e;
  }
  for (const double e : {1e-17, 1e-300, 5e-324}) {
    c.restitution = e;
    problem = dem::contact_params_problem("linear", c);
    ASSERT_TRUE(problem) << e;
    EXPECT_EQ(problem->field, "restitution");
    expect_invalid([&] { dem::make_contact_model("linear", c); }, "contact.restitution of");
  }
  // Ranges come first, as require_contact_params words them; an unknown model is named.
  c.restitution = 2;
  problem = dem::contact_params_problem("linear", c);
  ASSERT_TRUE(problem);
  EXPECT_EQ(problem->field, "restitution");
  EXPECT_EQ(problem->what, "must be in (0, 1] (got 2)");
  EXPECT_EQ(dem::contact_params_problem("spring", c)->field, "contact_model");
}

// The quantities a model computes for a contact must be finite: refused as the stiffness (or
// for the JKR scales the surface energy), for the particle against a wall.
TEST(ContactParams, ContactQuantitiesOutOfRangeAreRefusedNamingTheParameter) {
  dem::ContactParams c;
  c.normal_stiffness = 1e307;
  EXPECT_FALSE(dem::ContactLaw("linear", c).range_problem({1e-9, 1e-4, 0, 0}));
  auto problem = dem::ContactLaw("linear", c).range_problem({1e10, 100, 0, 0});  // k R* = 1e309
  ASSERT_TRUE(problem);
  EXPECT_EQ(problem->field, "normal_stiffness");
  c.youngs_modulus = 1e300;
  problem = dem::ContactLaw("hertz-mindlin", c).range_problem({1e10, 1e5, 0, 0});  // (4/3) E* R*^2
  ASSERT_TRUE(problem);
  EXPECT_EQ(problem->field, "youngs_modulus");
  c.youngs_modulus = 1e9;
  EXPECT_FALSE(dem::ContactLaw("jkr", c).range_problem({1e-9, 1e-4, 0.05, 0}));
  problem = dem::ContactLaw("jkr", c).range_problem({1e-9, 1e-4, 1e300, 0});  // F_C delta_C = inf
  ASSERT_TRUE(problem);
  EXPECT_EQ(problem->field, "surface_energy");
  EXPECT_NE(problem->what.find("F_C delta_C = inf J"), std::string::npos) << problem->what;
}

TEST(ContactModelTable, ListsTheModelsWithTheirAdhesionFlags) {
  const std::vector<dem::ContactModelInfo> models = DemSystem::available_contact_models();
  ASSERT_EQ(models.size(), 3u);
  EXPECT_EQ(models[0].name, "linear");
  EXPECT_FALSE(models[0].adhesive);
  EXPECT_EQ(models[1].name, "hertz-mindlin");
  EXPECT_FALSE(models[1].adhesive);
  EXPECT_EQ(models[2].name, "jkr");
  EXPECT_TRUE(models[2].adhesive);
  // The factory builds the alternative of that name.
  dem::ContactParams p;
  p.youngs_modulus = 1e9;
  EXPECT_TRUE(std::holds_alternative<dem::HertzMindlin>(dem::make_contact_model("hertz-mindlin", p)));
  EXPECT_TRUE(std::holds_alternative<dem::JkrContact>(dem::make_contact_model("jkr", p)));
  p.normal_stiffness = 1e3;
  EXPECT_TRUE(std::holds_alternative<dem::LinearSpringDashpot>(dem::make_contact_model("linear", p)));
}

DemSetup material_setup(const std::string& model) {
  DemSetup s;
  s.contact_model = model;
  s.substep = 1e-9;
  s.contact.youngs_modulus = 1e9;
  s.contact.normal_stiffness = 1e3;
  return s;
}

TEST(ContactModelTable, BadModelOrParameterThrowsNamingIt) {
  auto with = [](const std::string& model, auto change) {
    DemSetup s = material_setup(model);
    change(s);
    return s;
  };
  expect_invalid([&] { DemSystem(with("hooke", [](DemSetup&) {})); },
                 "contact_model must be one of linear, hertz-mindlin, jkr (got 'hooke')");
  for (const char* model : {"hertz-mindlin", "jkr"}) {
    expect_invalid([&] { DemSystem(with(model, [](DemSetup& s) { s.contact.youngs_modulus = 0; })); },
                   "contact.youngs_modulus must be > 0 Pa");
    expect_invalid([&] { DemSystem(with(model, [](DemSetup& s) { s.contact.poisson_ratio = 0.7; })); },
                   "contact.poisson_ratio must be in (-1, 0.5] (got 0.7)");
    expect_invalid([&] { DemSystem(with(model, [](DemSetup& s) { s.contact.restitution = 0; })); },
                   "contact.restitution must be in (0, 1]");
    expect_invalid([&] { DemSystem(with(model, [](DemSetup& s) { s.contact.friction = -1; })); },
                   "contact.friction must be >= 0");
    // These models do not read the linear stiffness.
    EXPECT_NO_THROW(DemSystem(with(model, [](DemSetup& s) { s.contact.normal_stiffness = 0; })));
  }
  expect_invalid([&] { DemSystem(with("jkr", [](DemSetup& s) { s.contact.surface_energy = -0.1; })); },
                 "contact.surface_energy must be >= 0 J/m^2");
  expect_invalid([&] { DemSystem(with("jkr", [](DemSetup& s) { s.contact.critical_rolling_angle = -1; })); },
                 "contact.critical_rolling_angle must be >= 0 rad");
  for (const char* model : {"linear", "hertz-mindlin"}) {
    expect_invalid([&] { DemSystem(with(model, [](DemSetup& s) { s.contact.surface_energy = 0.1; })); },
                   "needs an adhesive contact model");
    expect_invalid(
        [&] {
          DemSystem(with(model, [](DemSetup& s) {
            PlaneWall w = floor_wall();
            w.surface_energy = 0.1;
            s.walls = {w};
          }));
        },
        "walls[0]: surface_energy > 0 needs an adhesive contact model");
  }
  expect_invalid(
      [&] {
        DemSystem(with("jkr", [](DemSetup& s) {
          PlaneWall w = floor_wall();
          w.surface_energy = -1;
          s.walls = {w};
        }));
      },
      "walls[0]: surface_energy must be >= 0 J/m^2");
  // The linear model does not read the material.
  EXPECT_NO_THROW(DemSystem(with("linear", [](DemSetup& s) { s.contact.youngs_modulus = 0; })));
}

// ---------------------------------------------------------------------------------------------
// Hertz-Mindlin

dem::ContactKinematics at_rest(double overlap, double r_eff, double mass) {
  return dem_test::at_rest(overlap, r_eff, 0.0, mass);
}

HertzMindlin hertz_model(double youngs, double poisson, double e, double mu) {
  dem::ContactParams p;
  p.youngs_modulus = youngs;
  p.poisson_ratio = poisson;
  p.restitution = e;
  p.friction = mu;
  return HertzMindlin::from_params(p);
}

TEST(HertzMindlinKernel, ForceLawAndMindlinStiffness) {
  const double youngs = 0.99e9, nu = 0.31, mu = 0.3;  // the paper's coal (Table 4)
  const HertzMindlin model = hertz_model(youngs, nu, 0.6, mu);
  const double e_star = youngs / (2 * (1 - nu * nu));
  const double g_star = youngs / (4 * (2 - nu) * (1 + nu));
  EXPECT_NEAR(model.effective_modulus, e_star, 1e-15 * e_star);  // same formula: round-off
  EXPECT_NEAR(model.effective_shear_modulus, g_star, 1e-15 * g_star);
  const double r = 1.25e-6, m = 1e-13;
  for (const double delta : {1e-10, 1e-9, 2e-8}) {
    // Normal: (4/3) E* sqrt(R*) delta^(3/2), round-off of a reordered product (1e-14).
    ContactHistory h;
    dem::ContactLoad load = model(at_rest(delta, r, m), 0.0, h);
    const double fne = 4.0 / 3.0 * e_star * std::sqrt(r) * std::pow(delta, 1.5);
    EXPECT_NEAR(load.normal_force.z(), fne, 1e-14 * fne);
    EXPECT_NEAR(load.elastic_energy, 0.4 * fne * delta, 1e-14 * fne * delta);  // (2/5) F delta
    // Tangential: a spring stretched to 10 % of the Coulomb limit gives -k_t xi with Mindlin's
    // k_t = 8 G* sqrt(R* delta) (no velocity, dt = 0): round-off.
    const double kt = 8 * g_star * std::sqrt(r * delta);
    h.tangential_displacement = Vec3(0.1 * mu * fne / kt, 0, 0);
    load = model(at_rest(delta, r, m), 0.0, h);
    EXPECT_NEAR(load.tangential_force.x(), -0.1 * mu * fne, 1e-12 * mu * fne);
    // Beyond the limit: the force is mu F_ne, the spring rescaled to carry it.
    h.tangential_displacement = Vec3(0, -5 * mu * fne / kt, 0);
    load = model(at_rest(delta, r, m), 0.0, h);
    EXPECT_NEAR(load.tangential_force.y(), mu * fne, 1e-12 * mu * fne);
    EXPECT_NEAR(h.tangential_displacement.y(), -mu * fne / kt, 1e-12 * mu * fne / kt);
  }
  // No overlap, no force; non-adhesive: breaks at touching.
  ContactHistory h;
  EXPECT_EQ(model(at_rest(0.0, r, m), 0.0, h).normal_force, Vec3::Zero());
  EXPECT_EQ(model.break_separation(r, 0.1), 0.0);
}

// Rebound of a sphere from the floor (no gravity): returns the restitution and the contact time.
struct Rebound {
  double restitution, contact_time;
};

Rebound hertz_wall_rebound(double e, double v0, int steps_per_contact) {
  const double r = 2.5e-6, rho = 1400, youngs = 0.99e9, nu = 0.31;
  const double m = sphere_mass(r, rho);
  const double e_star = youngs / (2 * (1 - nu * nu));
  // Hertz contact time (elastic): 2.868 (m*^2 / (R* E*^2 v0))^(1/5).
  const double t_c = 2.868 * std::pow(m * m / (r * e_star * e_star * v0), 0.2);
  DemSetup s;
  s.contact_model = "hertz-mindlin";
  s.domain_hi = Vec3(1e-4, 1e-4, 1e-4);
  s.contact.youngs_modulus = youngs;
  s.contact.poisson_ratio = nu;
  s.contact.restitution = e;
  s.contact.friction = 0.3;
  s.substep = t_c / steps_per_contact;
  s.walls = {floor_wall()};
  // The scene check's estimate (dem::ContactLaw) is this duration: the elastic rebound below
  // measures it.
  EXPECT_NEAR(dem::ContactLaw("hertz-mindlin", s.contact).contact_time({m, r, 0, v0}).seconds, t_c, 1e-3 * t_c);
  DemSystem sys(s);
  sys.add_particle(make_particle(1, r, rho, Vec3(5e-5, 5e-5, r + 1e-3 * v0 * s.substep), Vec3(0, 0, -v0)));
  int first = -1, last = -1;
  for (int step = 0; step < 100 * steps_per_contact; ++step) {
    sys.advance(1);
    if (sys.contact_count() > 0) {
      if (first < 0) first = step;
      last = step;
    } else if (first >= 0) {
      break;
    }
  }
  EXPECT_GE(first, 0);
  EXPECT_EQ(sys.contact_count(), 0u);
  return {sys.particles().velocity[0].z() / v0, (last - first + 1) * s.substep / t_c};
}

TEST(HertzMindlinSystem, WallReboundHasTheRequestedRestitution) {
  for (const double e : {0.9, 0.6, 0.2}) {
    // The damping 2 sqrt(5/6) beta(e) sqrt(S_n m*) is exact for Hertz (checked by RK4 to 1e-6);
    // with 100 steps per contact the integration error is second order and the force and
    // damping start from zero (no onset jump): 0.5 % (observed +0.03 % to +0.3 %).
    const Rebound b = hertz_wall_rebound(e, 0.1, 100);
    EXPECT_NEAR(b.restitution, e, 0.005 * e) << "e = " << e;
    // e does not depend on the impact speed for Hertz with this damping: 0.5 % as above.
    EXPECT_NEAR(hertz_wall_rebound(e, 1.0, 100).restitution, b.restitution, 0.005 * e);
  }
  // Elastic (e = 1): the contact lasts the Hertz time 2.868 (m^2 / (R E*^2 v0))^(1/5) (the
  // constant to 4 digits, 0.02 %). It is counted in whole steps, +-1 step = 0.5 % at 200 steps
  // per contact: 1 %.
  const Rebound elastic = hertz_wall_rebound(1.0, 0.1, 200);
  EXPECT_NEAR(elastic.restitution, 1.0, 1e-3);  // O(dt^2) energy error of velocity Verlet
  EXPECT_NEAR(elastic.contact_time, 1.0, 0.01);
}

TEST(HertzMindlinSystem, SlidesWithKineticFrictionAboveTheCoulombLimit) {
  // A sphere on the floor under gravity, pushed at the contact height by 2 mu m g: it slides
  // with a = (f - mu m g) / m (the elastic normal force carries the weight); 1 % (the normal
  // mode left ringing perturbs F_ne slightly).
  const double r = 1e-3, rho = 2500, g = 9.81, mu = 0.4;
  const double m = sphere_mass(r, rho);
  DemSetup s;
  s.contact_model = "hertz-mindlin";
  s.domain_hi = Vec3(1, 1, 1);
  s.gravity = Vec3(0, 0, -g);
  s.contact.youngs_modulus = 1e7;
  s.contact.poisson_ratio = 0.3;
  s.contact.restitution = 0.5;
  s.contact.friction = mu;
  s.walls = {floor_wall()};
  const double e_star = 1e7 / (2 * (1 - 0.09));
  // Static overlap m g = (4/3) E* sqrt(r) delta^(3/2); step 1/50 of sqrt(m / k_N) there.
  const double delta = std::pow(m * g / (4.0 / 3.0 * e_star * std::sqrt(r)), 2.0 / 3.0);
  const double k_n = 2 * e_star * std::sqrt(r * delta);  // d F / d delta
  s.substep = 0.02 * std::sqrt(m / k_n);
  DemSystem sys(s);
  sys.add_particle(make_particle(1, r, rho, Vec3(0.1, 0.5, r - delta)));
  const double f = 2 * mu * m * g;
  sys.set_external_loads({Vec3(f, 0, 0)}, {Vec3(0, -r * f, 0)});
  sys.advance(2000);
  const double v1 = sys.particles().velocity[0].x();
  const int steps = 5000;
  sys.advance(steps);
  const double a = (sys.particles().velocity[0].x() - v1) / (steps * s.substep);
  EXPECT_NEAR(a, (f - mu * m * g) / m, 0.01 * mu * g);
}

// ---------------------------------------------------------------------------------------------
// The sub-step loop with the new models

// 216 particles (r = 5 um) on a jittered lattice in a periodic box at solid fraction 0.3, random
// velocities of ~0.2 m/s; the paper's material (Table 4), gamma = 0.05 J/m^2 for JKR, and for the
// linear model k_N = 200 N/m (about the JKR stiffness (4/3) E* a0 = 185 N/m here).
DemSystem adhesive_suspension(const std::string& model) {
  const double r = 5e-6, rho = 1400, side = 6, pitch = 2 * r * std::cbrt(kPi / 6 / 0.3);
  DemSetup s;
  s.contact_model = model;
  s.domain_hi = Vec3::Constant(side * pitch);
  s.periodic = {true, true, true};
  s.contact.youngs_modulus = 0.99e9;
  s.contact.poisson_ratio = 0.31;
  s.contact.restitution = 0.6;
  s.contact.friction = 0.3;
  s.contact.surface_energy = model == "jkr" ? 0.05 : 0.0;
  s.contact.normal_stiffness = 200;
  s.substep = 5e-10;  // paper Table 4
  DemSystem sys(s);
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  int id = 0;
  for (int x = 0; x < side; ++x) {
    for (int y = 0; y < side; ++y) {
      for (int z = 0; z < side; ++z) {
        const Vec3 jitter(unit(rng), unit(rng), unit(rng));
        ParticleInit p =
            make_particle(id++, r, rho, (Vec3(x, y, z) + Vec3::Constant(0.5)) * pitch + 0.1 * pitch * jitter,
                          0.2 * Vec3(unit(rng), unit(rng), unit(rng)));
        p.angular_velocity = 1e4 * Vec3(unit(rng), unit(rng), unit(rng));
        sys.add_particle(p);
      }
    }
  }
  return sys;
}

TEST(ContactModelLoop, SubStepsDoNotAllocate) {
  {  // the counter sees allocations (so that a zero below means something)
    g_allocations = 0;
    g_counting = true;
    std::vector<double> probe(10);
    g_counting = false;
    EXPECT_GE(g_allocations.load(), 1) << probe.size();
  }
  for (const char* model : {"linear", "hertz-mindlin", "jkr"}) {
    DemSystem sys = adhesive_suspension(model);
    // Warm-up: the buffers grow to the largest contact count seen (amortised); afterwards the
    // count stays within it, and a sub-step must not touch the heap at all.
    sys.advance(20000);
    const std::size_t contacts = sys.contact_count();
    g_allocations = 0;
    g_counting = true;
    sys.advance(2000);
    g_counting = false;
    EXPECT_EQ(g_allocations.load(), 0) << model << " (" << contacts << " contacts)";
  }
}

// The Verlet list (candidates within the skin, rebuilt after half a skin of displacement) must
// find exactly the overlapping pairs that a brute-force search over all pairs finds, at every
// sub-step, while the particles travel many skins (linear model: in contact iff overlapping).
TEST(ContactModelLoop, VerletListFindsExactlyTheOverlappingPairs) {
  DemSystem sys = adhesive_suspension("linear");
  for (Vec3& v : sys.mutable_particles().velocity) v *= 50;  // ~10 m/s: a skin every ~100 sub-steps
  const std::vector<Vec3> start = sys.particles().position;
  const Vec3 box = sys.setup().domain_hi - sys.setup().domain_lo;
  auto image = [&](Vec3 d) {
    for (int a = 0; a < 3; ++a) d[a] -= box[a] * std::round(d[a] / box[a]);
    return d;
  };
  std::size_t checked = 0;
  double travelled = 0;
  for (int step = 0; step < 3000; ++step) {
    sys.advance(1);
    const dem::Particles& p = sys.particles();
    std::vector<std::pair<std::int64_t, std::int64_t>> brute;
    for (std::size_t i = 0; i < p.size(); ++i)
      for (std::size_t j = i + 1; j < p.size(); ++j) {
        const double reach = p.radius[i] + p.radius[j];
        if (image(p.position[i] - p.position[j]).squaredNorm() < reach * reach)
          brute.emplace_back(std::min(p.id[i], p.id[j]), std::max(p.id[i], p.id[j]));
      }
    std::sort(brute.begin(), brute.end());
    ASSERT_EQ(sys.contact_pairs(), brute) << "sub-step " << step;
    checked += brute.size();
  }
  const dem::Particles& p = sys.particles();
  for (std::size_t i = 0; i < p.size(); ++i) travelled = std::max(travelled, image(p.position[i] - start[i]).norm());
  EXPECT_GT(checked, 1000u);              // contacts did occur
  EXPECT_GT(travelled, 10 * 0.2 * 5e-6);  // at least ten skins (R / 5) of travel
}

// Checkpoints: a fresh system restored from state() continues bit for bit like the original
// (contact forces, springs, JKR warm starts and wall contacts included), for every model.
TEST(ContactModelLoop, RestoredStateContinuesBitForBit) {
  for (const char* model : {"linear", "hertz-mindlin", "jkr"}) {
    DemSystem a = adhesive_suspension(model);
    a.advance(3000);
    const dem::DemState saved = a.state();
    ASSERT_GT(saved.pairs.size(), 0u) << model;
    DemSystem b(a.setup());
    b.restore(saved);
    EXPECT_EQ(b.contact_count(), a.contact_count()) << model;
    a.advance(2000);
    b.advance(2000);
    EXPECT_EQ(a.particles().position, b.particles().position) << model;
    EXPECT_EQ(a.particles().velocity, b.particles().velocity) << model;
    EXPECT_EQ(a.particles().angular_velocity, b.particles().angular_velocity) << model;
    EXPECT_EQ(a.particles().contact_force, b.particles().contact_force) << model;
    EXPECT_EQ(a.contact_pairs(), b.contact_pairs()) << model;
  }
}

TEST(ContactModelLoop, RestoredStateKeepsWallContacts) {
  DemSetup s;
  s.contact_model = "jkr";
  s.domain_hi = Vec3(60e-6, 60e-6, 60e-6);
  s.periodic = {true, true, false};
  s.gravity = Vec3(0, 0, -9.81);
  s.contact.youngs_modulus = 1e7;
  s.contact.surface_energy = 3e-3;
  s.contact.restitution = 0.6;
  s.contact.friction = 0.3;
  s.substep = 2e-9;
  dem::PlaneWall floor;
  s.walls.push_back(floor);
  DemSystem a(s);
  for (int i = 0; i < 6; ++i)
    a.add_particle(
        make_particle(i, 5e-6, 1400, Vec3(8e-6 + 9e-6 * i, 30e-6, 5.0e-6 + 1e-8 * i), Vec3(0.01 * (i % 3), 0, -0.02)));
  a.advance(4000);
  const dem::DemState saved = a.state();
  ASSERT_GT(saved.walls.size(), 0u);
  DemSystem b(s);
  b.restore(saved);
  a.advance(3000);
  b.advance(3000);
  EXPECT_EQ(a.particles().position, b.particles().position);
  EXPECT_EQ(a.particles().angular_velocity, b.particles().angular_velocity);
  EXPECT_EQ(a.contact_count(), b.contact_count());
}

TEST(ContactModelLoop, RestoreRefusesAnInconsistentStateAndKeepsItsOwn) {
  DemSystem a = adhesive_suspension("jkr");
  a.advance(500);
  const auto before = a.particles().position;
  dem::DemState bad = a.state();
  bad.particles.velocity.pop_back();
  dem_test::expect_invalid([&] { a.restore(bad); }, "differ in length");
  bad = a.state();
  bad.pairs.push_back({0, 123456, {}});
  dem_test::expect_invalid([&] { a.restore(bad); }, "unknown particle id 123456");
  bad = a.state();
  bad.walls.push_back({0, 7, {}});
  dem_test::expect_invalid([&] { a.restore(bad); }, "names wall 7");
  EXPECT_EQ(a.particles().position, before);
}

TEST(ContactModelLoop, JkrRunsAndCopiesAreBitIdentical) {
  DemSystem a = adhesive_suspension("jkr"), b = adhesive_suspension("jkr");
  a.advance(3000);
  b.advance(3000);
  DemSystem c = a;  // deep copy, contact history (all springs, contact radii) included
  a.advance(2000);
  b.advance(2000);
  c.advance(2000);
  EXPECT_GT(a.contact_count(), 0u);
  EXPECT_EQ(a.particles().position, b.particles().position);
  EXPECT_EQ(a.particles().angular_velocity, b.particles().angular_velocity);
  EXPECT_EQ(a.particles().position, c.particles().position);
  EXPECT_EQ(a.particles().angular_velocity, c.particles().angular_velocity);
}

TEST(ContactModelLoop, JkrSuspensionAggregatesWithoutGainingEnergy) {
  // Adhesive particles colliding at ~0.2 m/s in a periodic box stick into aggregates: the
  // contact count grows, kinetic plus stored energy falls (dashpots and bond breaking only
  // dissipate). The sum is not monotone at every step (the force jump at formation and the
  // shadow energy of velocity Verlet); sampled every 1000 steps, increases stay below 1e-3 of
  // the initial kinetic energy.
  DemSystem sys = adhesive_suspension("jkr");
  sys.advance(0);
  const double e0 = sys.kinetic_energy() + sys.elastic_energy();
  const std::size_t contacts0 = sys.contact_count();
  double energy = e0, worst_increase = 0;
  for (int k = 0; k < 40; ++k) {
    sys.advance(1000);
    const double now = sys.kinetic_energy() + sys.elastic_energy();
    worst_increase = std::max(worst_increase, now - energy);
    energy = now;
  }
  EXPECT_LT(worst_increase, 1e-3 * e0);
  EXPECT_LT(energy, 0.5 * e0);
  EXPECT_GT(sys.contact_count(), contacts0 + 20);
}

}  // namespace
