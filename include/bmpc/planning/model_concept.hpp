#pragma once
/// \file
/// \brief What the planner needs of a model: `PlanningModel`. The learned WorldModel is
/// one; a hand-written model of a known system is another.

#include <concepts>

#include "bmpc/math/gaussian.hpp"
#include "bmpc/math/random.hpp"
#include "bmpc/nn/tensor.hpp"

namespace bmpc {

/// \brief A model the MPPI planner can plan through. Batches are features × samples;
/// every call works on any number of columns up to the workspace's capacity and must
/// not allocate.
///
/// \code
/// struct MyModel {
///   using Scalar = float;
///   static constexpr int obs_dim = 4, action_dim = 1, latent_dim = 4;
///   struct Workspace {};
///   Workspace make_workspace(Index capacity) const;
///   void encode(ConstRef<obs_dim> obs, Ref<latent_dim> z, Workspace&) const;
///   void next(ConstRef<latent_dim> z, ConstRef<action_dim> a, Ref<latent_dim> z_next, Workspace&) const;
///   void reward(ConstRef<latent_dim> z, ConstRef<action_dim> a, Ref<1> r, Workspace&) const;
///   void value(ConstRef<latent_dim> z, Ref<1> v, Workspace&, Rng&) const;      // terminal value
///   void policy(ConstRef<latent_dim> z, ConstRef<action_dim> eps, const LogStdBounds&,
///               Ref<action_dim> action, Workspace&) const;                   // a sample
/// };
/// \endcode
template <typename M>
concept PlanningModel =
    requires { typename M::Scalar; typename M::Workspace; } &&
    requires(const M& m, typename M::Workspace& ws, Rng& rng, nn::Index n, const LogStdBounds& bounds,
             nn::ConstBatchRef<typename M::Scalar, M::obs_dim> obs,
             nn::ConstBatchRef<typename M::Scalar, M::latent_dim> z,
             nn::ConstBatchRef<typename M::Scalar, M::action_dim> a,
             nn::BatchRef<typename M::Scalar, M::latent_dim> z_out,
             nn::BatchRef<typename M::Scalar, M::action_dim> a_out,
             nn::BatchRef<typename M::Scalar, 1> scalar_out) {
      { M::obs_dim } -> std::convertible_to<int>;
      { M::action_dim } -> std::convertible_to<int>;
      { M::latent_dim } -> std::convertible_to<int>;
      { m.make_workspace(n) } -> std::same_as<typename M::Workspace>;
      m.encode(obs, z_out, ws);
      m.next(z, a, z_out, ws);
      m.reward(z, a, scalar_out, ws);
      m.value(z, scalar_out, ws, rng);
      m.policy(z, a, bounds, a_out, ws);
    };

}  // namespace bmpc
