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

// Checks the parameters `model` reads (in table order) against what ContactParams may hold:
// throws std::invalid_argument "contact.NAME must be RANGE (got VALUE)" for the first outside.
void require_contact_params(std::string_view model, const ContactParams& c);

// "linear, hertz-mindlin or jkr".
std::string contact_model_list();
// The models and the parameters each reads (name, symbol, unit, range, default, meaning), for
// dem_server's --help.
std::string contact_models_help();

// ---- the checks before a run --------------------------------------------------------------------

// Contact time sqrt(m_min / k_N) [s] of `model` with the parameters `c` for the smallest
// particles (mass min_mass [kg], radius min_radius [m]): k_N is the model's normal stiffness for a
// pair of them (the linear k_N; Hertz and JKR: (4/3) E* a at the JKR zero-load radius a0 or at
// a = R*/10, an overlap of 1 % of R*, whichever is larger). Throws std::invalid_argument as
// make_contact_model does for an unknown model or parameters out of range.
double contact_time(std::string_view model, const ContactParams& c, double min_mass, double min_radius);

// A DEM step is stable up to a fifth of the contact time; contacts resolved by fewer than 20
// steps are not accurate.
inline constexpr double kStableStepsPerContact = 5;
inline constexpr double kAccurateStepsPerContact = 20;
inline double largest_stable_substep(double contact_time) { return contact_time / kStableStepsPerContact; }
inline double largest_accurate_substep(double contact_time) { return contact_time / kAccurateStepsPerContact; }

}  // namespace dem
