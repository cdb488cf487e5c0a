// The table of contact models: the alternatives of ContactModel, one file per model. A model is
// found by its kName, built (and its parameters validated) by its from_params, and the force
// loops in dem.cpp are instantiated for each alternative and dispatched once per sub-step with
// std::visit, so the per-contact call is static. Adding a model: write its file (see
// contact_common.hpp for what a model provides), add its type to the list below, its name to
// kContactModelNames and its parameters to kContactParams (dem/contact_params.hpp).
#pragma once

#include <string>
#include <string_view>
#include <utility>
#include <variant>
#include <vector>

#include "dem/dem.hpp"
#include "hertz_mindlin_contact.hpp"
#include "jkr_contact.hpp"
#include "linear_contact.hpp"

namespace dem {

using ContactModel = std::variant<LinearSpringDashpot, HertzMindlin, JkrContact>;

namespace detail {

template <std::size_t... I>
constexpr bool names_agree(std::index_sequence<I...>) {
  return ((std::variant_alternative_t<I, ContactModel>::kName == kContactModelNames[I]) && ...);
}
static_assert(std::variant_size_v<ContactModel> == kContactModelCount &&
                  names_agree(std::make_index_sequence<kContactModelCount>{}),
              "the model table and kContactModelNames (dem/contact_params.hpp) must list the same models");

template <std::size_t... I>
std::vector<ContactModelInfo> contact_model_table(std::index_sequence<I...>) {
  return {ContactModelInfo{std::string(std::variant_alternative_t<I, ContactModel>::kName),
                           std::variant_alternative_t<I, ContactModel>::kAdhesive}...};
}

template <std::size_t... I>
bool make_contact_model(std::string_view name, const ContactParams& params, ContactModel& out,
                        std::index_sequence<I...>) {
  auto try_one = [&](auto tag) {
    using Model = std::variant_alternative_t<decltype(tag)::value, ContactModel>;
    if (name != Model::kName) return false;
    out = Model::from_params(params);
    return true;
  };
  return (try_one(std::integral_constant<std::size_t, I>{}) || ...);
}

}  // namespace detail

// Names and adhesion flags, in table order.
inline std::vector<ContactModelInfo> contact_model_table() {
  return detail::contact_model_table(std::make_index_sequence<std::variant_size_v<ContactModel>>{});
}

// The model called `name`, built from `params`. Throws std::invalid_argument for an unknown name
// (listing the known ones) or a parameter out of range (naming it).
inline ContactModel make_contact_model(std::string_view name, const ContactParams& params) {
  ContactModel model;
  if (detail::make_contact_model(name, params, model, std::make_index_sequence<std::variant_size_v<ContactModel>>{})) {
    return model;
  }
  std::string known;
  for (const ContactModelInfo& m : contact_model_table()) {
    known += (known.empty() ? "" : ", ") + m.name;
  }
  throw std::invalid_argument("contact_model must be one of " + known + " (got '" + std::string(name) + "')");
}

// Whether the model called `name` is adhesive (false for an unknown name).
inline bool contact_model_is_adhesive(std::string_view name) {
  for (const ContactModelInfo& m : contact_model_table()) {
    if (m.name == name) return m.adhesive;
  }
  return false;
}

}  // namespace dem
