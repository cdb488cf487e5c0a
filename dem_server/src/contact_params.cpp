// The contact parameters' table at work (contact_params.hpp): range texts, the models' checks,
// the help text and the contact time of the step limit.
#include "dem/contact_params.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <utility>
#include <variant>

#include "contact_models.hpp"

namespace dem {

namespace {

std::string number(double v) {
  std::ostringstream out;
  out.precision(6);
  out << v;
  return out.str();
}

}  // namespace

std::string ParamRange::text(std::string_view unit) const {
  const bool has_lower = std::isfinite(lower), has_upper = std::isfinite(upper);
  std::ostringstream out;
  out.precision(6);
  if (has_lower && has_upper) {
    out << "in " << (lower_open ? "(" : "[") << lower << ", " << upper << (upper_open ? ")" : "]");
  } else if (has_lower) {
    out << (lower_open ? "> " : ">= ") << lower;
  } else if (has_upper) {
    out << (upper_open ? "< " : "<= ") << upper;
  } else {
    out << "finite";
  }
  if (!unit.empty()) out << ' ' << unit;
  return out.str();
}

bool ContactParamInfo::read_by(std::string_view model) const {
  const auto at = std::find(kContactModelNames.begin(), kContactModelNames.end(), model);
  return at != kContactModelNames.end() && refusal[std::size_t(at - kContactModelNames.begin())].empty();
}

std::string ContactParamInfo::held_text() const {
  if (default_rule.empty()) return range.text(unit);
  ParamRange held = range;  // 0 stands for the rule: the range closes at 0
  if (held.lower == 0) held.lower_open = false;
  return held.text(unit) + ", 0 selecting " + std::string(default_rule);
}

const ContactParamInfo& contact_parameter(std::string_view name) {
  for (const ContactParamInfo& p : kContactParams)
    if (p.name == name) return p;
  throw std::invalid_argument("no contact parameter '" + std::string(name) + "'");
}

std::optional<DerivedProblem> contact_range_problem(std::string_view model, const ContactParams& c) {
  for (const ContactParamInfo& p : kContactParams) {
    if (!p.member || !p.read_by(model)) continue;
    const double v = c.*p.member;
    if (!p.holds(v))
      return DerivedProblem{std::string(p.name), "must be " + p.held_text() + " (got " + number(v) + ")"};
  }
  return std::nullopt;
}

void require_contact_params(std::string_view model, const ContactParams& c) {
  throw_if(contact_range_problem(model, c));
}

namespace {

template <std::size_t... I>
std::optional<DerivedProblem> params_problem_of(std::string_view name, const ContactParams& c,
                                                std::index_sequence<I...>) {
  std::optional<DerivedProblem> out;
  const bool known = ((name == std::variant_alternative_t<I, ContactModel>::kName
                           ? (out = std::variant_alternative_t<I, ContactModel>::params_problem(c), true)
                           : false) ||
                      ...);
  if (!known)
    return DerivedProblem{"contact_model",
                          "must be one of " + contact_model_list() + " (got '" + std::string(name) + "')"};
  return out;
}

}  // namespace

std::optional<DerivedProblem> contact_params_problem(std::string_view model, const ContactParams& c) {
  return params_problem_of(model, c, std::make_index_sequence<std::variant_size_v<ContactModel>>{});
}

std::string contact_model_list() {
  std::string out;
  for (std::size_t i = 0; i < kContactModelCount; ++i) {
    if (i > 0) out += i + 1 == kContactModelCount ? " or " : ", ";
    out += kContactModelNames[i];
  }
  return out;
}

std::string contact_models_help() {
  std::ostringstream out;
  out.precision(6);
  out << "Contact models and the parameters each reads (scene.proto Particles; unit, range, default):\n";
  for (std::string_view model : kContactModelNames) {
    out << "  " << model << (contact_model_is_adhesive(model) ? " (adhesive)" : "") << "\n";
    for (const ContactParamInfo& p : kContactParams) {
      if (!p.read_by(model)) continue;
      out << "    " << p.name << std::string(24 - std::min<std::size_t>(23, p.name.size()), ' ') << p.symbol;
      if (!p.unit.empty()) out << " [" << p.unit << "]";
      out << " " << p.range.text("") << ", ";
      if (p.default_value)
        out << "default " << *p.default_value;
      else if (!p.default_rule.empty())
        out << "default " << p.default_rule;
      else
        out << "required";
      out << ": " << p.meaning << "\n";
    }
  }
  return out.str();
}

struct ContactLaw::Impl {
  ContactModel model;
};

ContactLaw::ContactLaw(std::string_view model, const ContactParams& c)
    : impl_(std::make_unique<Impl>(Impl{make_contact_model(model, c)})) {}
ContactLaw::~ContactLaw() = default;
ContactLaw::ContactLaw(const ContactLaw& other) : impl_(std::make_unique<Impl>(*other.impl_)) {}
ContactLaw& ContactLaw::operator=(const ContactLaw& other) {
  if (this != &other) impl_ = std::make_unique<Impl>(*other.impl_);
  return *this;
}

ContactTime ContactLaw::contact_time(const ContactCase& contact) const {
  return std::visit([&](const auto& m) { return m.contact_time(contact); }, impl_->model);
}

std::optional<DerivedProblem> ContactLaw::range_problem(const ContactCase& contact) const {
  return std::visit([&](const auto& m) { return m.range_problem(contact); }, impl_->model);
}

}  // namespace dem
