#pragma once
/// \file
/// \brief `DeployConfig`: the settings a deployed model is used with, the model's and
/// the planner's, without the learner's or the agent's.

#include "bmpc/io/config_text.hpp"
#include "bmpc/model/config.hpp"
#include "bmpc/planning/config.hpp"

namespace bmpc {

/// \brief What a deployed model needs besides its sizes: what its weights mean and the
/// planner it was trained with. A model file records its agent's whole configuration
/// (section "config.agent"); these are its "model." and "planner." settings, and
/// AgentConfig::deploy() gives an agent's own.
struct DeployConfig {
  ModelConfig model;   ///< discount, two-hot support, policy heads, terminations
  MppiConfig planner;  ///< the settings of a matching Mppi

  /// Calls v.field(name, member, help) for every setting, as "model.…" and "planner.…"
  /// (the names they have in an AgentConfig).
  template <typename V>
  void visit_fields(V&& v) {
    io::visit_prefixed(model, v, "model.");
    io::visit_prefixed(planner, v, "planner.");
  }

  /// Throws ConfigError naming the first invalid value.
  void validate() const {
    model.validate();
    planner.validate();
  }

  /// Equal when every setting is.
  friend bool operator==(const DeployConfig&, const DeployConfig&) = default;
};

}  // namespace bmpc
