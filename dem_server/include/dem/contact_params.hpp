// The contact models and their parameters, declared once: each parameter's name, unit, range,
// default and which models read it (kContactParams below). Read by every model's from_params,
// the scene check (coordinator/scene_particles.cpp), dem_server's --contact help and the
// service's copy of the setup. Also the checks a caller makes before a run: the contact time
// and the sub-steps it needs. Plain C++: no sockets, no protobuf.
//
// Units: SI (m, kg, s, N, Pa, J/m^2, rad).
#pragma once

#include <array>
#include <cmath>
#include <cstddef>
#include <limits>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>

namespace dem {

// ---- the models ---------------------------------------------------------------------------------

// Names of the contact models (DemSetup::contact_model), in the order of the model table
// (dem_server/src/contact_models.hpp, which checks that the models' kName agree).
inline constexpr std::string_view kLinear = "linear";
inline constexpr std::string_view kHertzMindlin = "hertz-mindlin";
inline constexpr std::string_view kJkr = "jkr";
inline constexpr std::array<std::string_view, 3> kContactModelNames{kLinear, kHertzMindlin, kJkr};
inline constexpr std::size_t kContactModelCount = kContactModelNames.size();

// ---- the parameters -----------------------------------------------------------------------------

// Contact parameters of all models; each model reads those kContactParams gives it. Constructed
// with the declared defaults (0 where a parameter has none).
struct ContactParams {
  ContactParams();
  double normal_stiffness = 0;
  double tangential_stiffness = 0;  // 0: the default rule, (2/7) normal_stiffness
  double restitution = 0;
  double friction = 0;
  double youngs_modulus = 0;
  double poisson_ratio = 0;
  double surface_energy = 0;
  double critical_rolling_angle = 0;
};

// Allowed values: finite, between the bounds (an infinite bound is none).
struct ParamRange {
  double lower = -std::numeric_limits<double>::infinity();
  bool lower_open = true;
  double upper = std::numeric_limits<double>::infinity();
  bool upper_open = true;

  bool contains(double v) const {
    return std::isfinite(v) && (lower_open ? v > lower : v >= lower) && (upper_open ? v < upper : v <= upper);
  }
  // As the messages say it, unit last: "> 0 N/m", ">= 0 rad", "in (-1, 0.5]".
  std::string text(std::string_view unit) const;
};
constexpr ParamRange above(double lower) { return {lower, true}; }
constexpr ParamRange at_least(double lower) { return {lower, false}; }
constexpr ParamRange above_up_to(double lower, double upper) { return {lower, true, upper, false}; }

// The order in which a scene's parameters are checked: the model's stiffness, its adhesion, then
// its damping and friction.
enum class ParamGroup { kStiffness, kAdhesion, kDissipation };

// What a scene that gives a parameter to a model that does not read it is told.
namespace refusal_text {
inline constexpr std::string_view kReads = "";  // the model reads it
inline constexpr std::string_view kNoMaterial =
    "is not used by the linear contact model; choose contact_model: JKR or HERTZ_MINDLIN";
inline constexpr std::string_view kNotAdhesive = "needs an adhesive contact model (contact_model: JKR)";
inline constexpr std::string_view kLinearStiffness = "is for the linear model; this model uses youngs_modulus";
inline constexpr std::string_view kLinearTangential =
    "is for the linear model; this model's tangential stiffness is Mindlin's 8 G* a, from youngs_modulus and "
    "poisson_ratio";
}  // namespace refusal_text

struct ContactParamInfo {
  std::string_view name;     // the field in scene.proto Particles, coupling.proto DemSetup, ContactParams
  std::string_view symbol;   // as physics.md writes it
  std::string_view unit;     // "" for a pure number
  std::string_view meaning;  // one line
  ParamGroup group;
  ParamRange range;                     // of a value given
  std::optional<double> default_value;  // taken when none is given
  std::string_view default_rule;        // or a default that other values give ("" none)
  // Per model, in kContactModelNames' order: refusal_text::kReads when the model reads the
  // parameter, else what a scene giving it to that model is told.
  std::array<std::string_view, kContactModelCount> refusal;
  double ContactParams::*member;  // nullptr: not in ContactParams

  bool required() const { return !default_value && default_rule.empty(); }
  bool read_by(std::string_view model) const;
  // What ContactParams may hold: the range, and 0 for a default rule. "> 0 N/m", or for
  // tangential_stiffness ">= 0 N/m, 0 selecting 2/7 normal_stiffness".
  bool holds(double v) const { return range.contains(v) || (!default_rule.empty() && v == 0); }
  std::string held_text() const;
};

// The table. Its order is the order in which from_params checks the parameters.
namespace refusal_text {
// Short names for the table below.
inline constexpr std::array<std::string_view, kContactModelCount> kAllRead{kReads, kReads, kReads};
}  // namespace refusal_text
inline constexpr std::array<ContactParamInfo, 9> kContactParams{{
    {.name = "normal_stiffness",
     .symbol = "k_N",
     .unit = "N/m",
     .meaning = "normal spring stiffness",
     .group = ParamGroup::kStiffness,
     .range = above(0),
     .default_value = std::nullopt,
     .default_rule = "",
     .refusal = {refusal_text::kReads, refusal_text::kLinearStiffness, refusal_text::kLinearStiffness},
     .member = &ContactParams::normal_stiffness},
    {.name = "tangential_stiffness",
     .symbol = "k_T",
     .unit = "N/m",
     .meaning = "tangential spring stiffness",
     .group = ParamGroup::kStiffness,
     .range = above(0),
     .default_value = std::nullopt,
     .default_rule = "2/7 normal_stiffness",
     .refusal = {refusal_text::kReads, refusal_text::kLinearTangential, refusal_text::kLinearTangential},
     .member = &ContactParams::tangential_stiffness},
    {.name = "youngs_modulus",
     .symbol = "E",
     .unit = "Pa",
     .meaning = "Young's modulus of the one material of all particles and walls",
     .group = ParamGroup::kStiffness,
     .range = above(0),
     .default_value = std::nullopt,
     .default_rule = "",
     .refusal = {refusal_text::kNoMaterial, refusal_text::kReads, refusal_text::kReads},
     .member = &ContactParams::youngs_modulus},
    {.name = "poisson_ratio",
     .symbol = "nu",
     .unit = "",
     .meaning = "Poisson ratio of that material",
     .group = ParamGroup::kStiffness,
     .range = above_up_to(-1, 0.5),
     .default_value = 0.3,
     .default_rule = "",
     .refusal = {refusal_text::kNoMaterial, refusal_text::kReads, refusal_text::kReads},
     .member = &ContactParams::poisson_ratio},
    {.name = "restitution",
     .symbol = "e",
     .unit = "",
     .meaning = "coefficient of restitution of a binary collision; sets the normal damping",
     .group = ParamGroup::kDissipation,
     .range = above_up_to(0, 1),
     .default_value = 0.5,
     .default_rule = "",
     .refusal = refusal_text::kAllRead,
     .member = &ContactParams::restitution},
    {.name = "friction",
     .symbol = "mu_f",
     .unit = "",
     .meaning = "Coulomb sliding friction coefficient",
     .group = ParamGroup::kDissipation,
     .range = at_least(0),
     .default_value = 0.5,
     .default_rule = "",
     .refusal = refusal_text::kAllRead,
     .member = &ContactParams::friction},
    {.name = "surface_energy",
     .symbol = "gamma",
     .unit = "J/m^2",
     .meaning = "surface energy of the particles (0: no adhesion); work of adhesion 2 gamma",
     .group = ParamGroup::kAdhesion,
     .range = at_least(0),
     .default_value = 0.0,
     .default_rule = "",
     .refusal = {refusal_text::kNoMaterial, refusal_text::kNotAdhesive, refusal_text::kReads},
     .member = &ContactParams::surface_energy},
    {.name = "critical_rolling_angle",
     .symbol = "xi_crit/R*",
     .unit = "rad",
     .meaning = "limit of the rolling spring over R* (the paper's Table 4)",
     .group = ParamGroup::kAdhesion,
     .range = at_least(0),
     .default_value = 0.01,
     .default_rule = "",
     .refusal = {refusal_text::kNotAdhesive, refusal_text::kNotAdhesive, refusal_text::kReads},
     .member = &ContactParams::critical_rolling_angle},
    // Held per wall (PlaneWall::surface_energy), not in ContactParams.
    {.name = "wall_surface_energy",
     .symbol = "gamma_w",
     .unit = "J/m^2",
     .meaning = "surface energy of the adhesive walls",
     .group = ParamGroup::kAdhesion,
     .range = at_least(0),
     .default_value = std::nullopt,
     .default_rule = "surface_energy",
     .refusal = {refusal_text::kNoMaterial, refusal_text::kNotAdhesive, refusal_text::kReads},
     .member = nullptr},
}};

inline ContactParams::ContactParams() {
  for (const ContactParamInfo& p : kContactParams)
    if (p.member && p.default_value) this->*p.member = *p.default_value;
}

// The entry called `name`; throws std::invalid_argument for a name not in the table.
const ContactParamInfo& contact_parameter(std::string_view name);

// What is wrong with a value derived from the input, and the input that causes it. `field` is
// a contact parameter (kContactParams' name, or "contact_model"), a ParticleInit field
// ("radius", "density", "velocity", "angular_velocity") or a DemSetup field ("gravity").
// `what` reads after the field's name: "must be > 0 N/m (got -1)", "gives a mass of inf kg ...".
struct DerivedProblem {
  std::string field;
  std::string what;
};

// Checks the parameters `model` reads (in table order) against what ContactParams may hold:
// the first outside, as {NAME, "must be RANGE (got VALUE)"}; nullopt when all are inside.
std::optional<DerivedProblem> contact_range_problem(std::string_view model, const ContactParams& c);
// As contact_range_problem, throwing std::invalid_argument "contact.NAME must be RANGE (got VALUE)".
void require_contact_params(std::string_view model, const ContactParams& c);
// contact_range_problem, then the constants the model derives from the parameters (effective
// moduli, the damping) that are not finite or do not hold (the linear model's damping ratio for a
// restitution too small to invert): what make_contact_model refuses, as a problem.
std::optional<DerivedProblem> contact_params_problem(std::string_view model, const ContactParams& c);

// "linear, hertz-mindlin or jkr".
std::string contact_model_list();
// The models and the parameters each reads (name, symbol, unit, range, default, meaning), for
// dem_server's --help.
std::string contact_models_help();

// ---- the checks before a run --------------------------------------------------------------------

// What a derived size, mass, stiffness, time or energy scale must be: finite, positive and not
// below the smallest normal double (a subnormal number has lost its precision, and its inverse
// overflows).
inline bool is_normal_positive(double v) { return std::isfinite(v) && v >= std::numeric_limits<double>::min(); }

// One kind of contact, for the checks before a run: two particles alike (m* = m/2, R* = R/2), or a
// particle against a wall (m* = m, R* = R).
struct ContactCase {
  double reduced_mass = 0;      // m* [kg]
  double effective_radius = 0;  // R* [m]
  double surface_energy = 0;    // gamma of the contact [J/m^2]; 0 without adhesion
  double impact_speed = 0;      // relative normal speed as the contact forms [m/s]; 0: none known
};

// What sets the contact time of a case.
enum class ContactTimeBasis {
  kSpring,    // linear: the half period pi sqrt(m*/k_N) of the spring, whatever the speed
  kDamping,   // linear, damping ratio zeta above 1/2 (e < 0.3): the dashpot's time pi m*/eta_N,
              // eta_N = 2 zeta sqrt(m* k_N), is the shorter (the explicit dashpot's own limit)
  kImpact,    // Hertz (and JKR): a collision at the impact speed v, 2.868 (m*^2 / (R* E*^2 v))^(1/5)
  kNoSpeed,   // Hertz (and JKR) with no impact speed: pi sqrt(m*/k) with k = (4/3) E* a at
              // a = R*/10, an overlap of 1 % of R*
  kAdhesion,  // JKR with adhesion: pi sqrt(m*/k0), k0 = (4/3) E* a0 at the zero-load radius a0,
              // where it is shorter than the impact's (the contact stiffness at zero load)
};

struct ContactTime {
  double seconds = 0;  // the duration of the (undamped) binary collision [s]
  ContactTimeBasis basis = ContactTimeBasis::kSpring;
  double stiffness = 0;         // k [N/m] of kSpring, kDamping, kNoSpeed, kAdhesion; 0 for kImpact
  double peak_overlap = 0;      // largest overlap of the collision at the impact speed [m]; 0 with none
  double zero_load_radius = 0;  // JKR a0 [m]; 0 without adhesion
};

// The contact law of a model with its parameters, built once (the linear model's damping is a
// root solve), for the checks a caller makes before a run.
class ContactLaw {
 public:
  // Throws std::invalid_argument as make_contact_model does (contact_params_problem, as text).
  ContactLaw(std::string_view model, const ContactParams& c);
  ~ContactLaw();
  ContactLaw(const ContactLaw&);
  ContactLaw& operator=(const ContactLaw&);

  // The duration of a binary collision of the case (ContactTimeBasis says which law sets it).
  ContactTime contact_time(const ContactCase& contact) const;
  // The first quantity the model computes for a contact of the case that is not finite: its
  // stiffness and damping, the force and the stored energy at an overlap of R*; JKR: the pull-off
  // force, a0, delta_C and the work of adhesion. Named after its parameter (normal_stiffness,
  // youngs_modulus; surface_energy for the JKR scales). Each grows with m* and R*: a particle
  // against a wall bounds all its pairs. nullopt when all are finite.
  std::optional<DerivedProblem> range_problem(const ContactCase& contact) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// A DEM step is stable up to a fifth of the contact time; contacts resolved by fewer than 20
// steps are not accurate.
inline constexpr double kStableStepsPerContact = 5;
inline constexpr double kAccurateStepsPerContact = 20;
inline double largest_stable_substep(double contact_time) { return contact_time / kStableStepsPerContact; }
inline double largest_accurate_substep(double contact_time) { return contact_time / kAccurateStepsPerContact; }

}  // namespace dem
