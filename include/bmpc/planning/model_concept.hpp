#pragma once
/// \file
/// \brief What the planner needs of a model: `PlanningModel`, and
/// `check_planning_model<M>()`, which names each missing member in one sentence. The
/// learned `Model` is one; a hand-written model of a known system is another
/// (examples/hand_model/, docs/planning-models.md).

#include <concepts>

#include "bmpc/math/random.hpp"
#include "bmpc/nn/tensor.hpp"

namespace bmpc {

/// \brief Which policy sample the planner asks a model for.
struct PolicyQuery {
  int policy = 0;        ///< which of the model's policies (0 unless it has several)
  bool explore = false;  ///< a reanalysis plan: the policy's exploration bounds
};

namespace detail {

template <typename M>
concept HasTypes = requires {
  typename M::Scalar;
  typename M::Workspace;
};

template <typename M>
concept HasSizes = requires {
  { M::obs_dim } -> std::convertible_to<int>;
  { M::action_dim } -> std::convertible_to<int>;
  { M::latent_dim } -> std::convertible_to<int>;
} && (M::obs_dim > 0) && (M::action_dim > 0) && (M::latent_dim > 0);

template <typename M>
using Obs = nn::ConstBatchRef<typename M::Scalar, M::obs_dim>;
template <typename M>
using Latent = nn::ConstBatchRef<typename M::Scalar, M::latent_dim>;
template <typename M>
using Actions = nn::ConstBatchRef<typename M::Scalar, M::action_dim>;
template <typename M, int Rows>
using Out = nn::BatchRef<typename M::Scalar, Rows>;

template <typename M>
concept HasWorkspace = requires(const M& m, nn::Index n) {
  { m.make_workspace(n) } -> std::same_as<typename M::Workspace>;
};

template <typename M>
concept HasEncode = requires(const M& m, typename M::Workspace& ws, Obs<M> obs, Out<M, M::latent_dim> z) {
  m.encode(obs, z, ws);
};

template <typename M>
concept HasNext = requires(const M& m, typename M::Workspace& ws, Latent<M> z, Actions<M> a,
                           Out<M, M::latent_dim> z_next) { m.next(z, a, z_next, ws); };

template <typename M>
concept HasReward = requires(const M& m, typename M::Workspace& ws, Latent<M> z, Actions<M> a, Out<M, 1> r) {
  m.reward(z, a, r, ws);
};

template <typename M>
concept HasDiscount = requires(const M& m) {
  { m.discount() } -> std::convertible_to<double>;
};

template <typename M>
concept HasStateValue = requires(const M& m, typename M::Workspace& ws, Rng& rng, Latent<M> z, Out<M, 1> v) {
  m.value(z, v, ws, rng);
};

/// `m.action_value(z, a, v, ws, rng)`: the terminal value is Q(z_H, a_H) at a policy
/// sample a_H instead of V(z_H).
template <typename M>
concept HasActionValue = requires(const M& m, typename M::Workspace& ws, Rng& rng, Latent<M> z, Actions<M> a,
                                  Out<M, 1> v) { m.action_value(z, a, v, ws, rng); };

}  // namespace detail

/// `m.policy(z, eps, PolicyQuery, a_out, ws)`: a sample of the model's policy from
/// standard-normal noise `eps`. Needed for the policy trajectories (num_pi_trajs > 0)
/// and for the terminal action of an action-value model.
template <typename M>
concept HasPolicy = detail::HasTypes<M> && detail::HasSizes<M> &&
                    requires(const M& m, typename M::Workspace& ws, detail::Latent<M> z,
                             detail::Actions<M> eps, PolicyQuery q,
                             detail::Out<M, M::action_dim> a) { m.policy(z, eps, q, a, ws); };

/// The number of policies a model offers: `M::num_policies` when it declares one, else 1.
template <typename M>
constexpr int num_policies_of() {
  if constexpr (requires { M::num_policies; }) {
    return M::num_policies;
  } else {
    return 1;
  }
}

/// `m.termination(z, done_out, ws)`: 1 where z is a terminal state, else 0. Optional:
/// a model without it never terminates.
template <typename M>
concept HasTermination = detail::HasTypes<M> && detail::HasSizes<M> &&
                         requires(const M& m, typename M::Workspace& ws, detail::Latent<M> z,
                                  detail::Out<M, 1> done) { m.termination(z, done, ws); };

/// \brief A model the MPPI planner can plan through. Batches are features × samples;
/// every call works on any number of columns up to the workspace's capacity and must
/// not allocate.
///
/// \code
/// struct MyModel {
///   using Scalar = float;
///   static constexpr int obs_dim = 2, action_dim = 1, latent_dim = 2;
///   struct Workspace {};
///   Workspace make_workspace(Index capacity) const;
///   double discount() const;                                               // γ of the returns
///   void encode(ConstRef<obs_dim> obs, Ref<latent_dim> z, Workspace&) const;
///   void next(ConstRef<latent_dim> z, ConstRef<action_dim> a, Ref<latent_dim> z_next, Workspace&) const;
///   void reward(ConstRef<latent_dim> z, ConstRef<action_dim> a, Ref<1> r, Workspace&) const;
///   void value(ConstRef<latent_dim> z, Ref<1> v, Workspace&, Rng&) const;  // terminal value
///   // optional:
///   void policy(ConstRef<latent_dim> z, ConstRef<action_dim> eps, PolicyQuery,
///               Ref<action_dim> a, Workspace&) const;                      // prior samples
///   void termination(ConstRef<latent_dim> z, Ref<1> done, Workspace&) const;
/// };
/// \endcode
/// Instead of `value`, a model may offer `action_value(z, a, v, ws, rng)`: the planner
/// then evaluates it at a policy sample at z_H.
template <typename M>
concept PlanningModel =
    detail::HasTypes<M> && detail::HasSizes<M> && detail::HasWorkspace<M> &&
    detail::HasEncode<M> && detail::HasNext<M> && detail::HasReward<M> &&
    detail::HasDiscount<M> && (detail::HasStateValue<M> || detail::HasActionValue<M>) &&
    (!detail::HasActionValue<M> || HasPolicy<M>);

/// Checks `M` where a planner is built, one sentence per missing member
/// (docs/planning-models.md).
template <typename M>
constexpr bool check_planning_model() {
  using namespace detail;
  static_assert(HasTypes<M>,
                "bmpc: a planning model needs the types `Scalar` and `Workspace`; see docs/planning-models.md");
  if constexpr (HasTypes<M>) {
    static_assert(HasSizes<M>,
                  "bmpc: a planning model needs `static constexpr int obs_dim, action_dim, latent_dim` (positive)");
    if constexpr (HasSizes<M>) {
      static_assert(HasWorkspace<M>, "bmpc: a planning model needs `Workspace make_workspace(Index capacity) const`");
      static_assert(HasEncode<M>,
                    "bmpc: a planning model needs `void encode(ConstRef<obs_dim> obs, Ref<latent_dim> z, "
                    "Workspace&) const`");
      static_assert(HasNext<M>,
                    "bmpc: a planning model needs `void next(ConstRef<latent_dim> z, ConstRef<action_dim> a, "
                    "Ref<latent_dim> z_next, Workspace&) const`");
      static_assert(HasReward<M>,
                    "bmpc: a planning model needs `void reward(ConstRef<latent_dim> z, ConstRef<action_dim> a, "
                    "Ref<1> r, Workspace&) const`");
      static_assert(HasDiscount<M>, "bmpc: a planning model needs `double discount() const`, the γ of its returns");
      static_assert(HasStateValue<M> || HasActionValue<M>,
                    "bmpc: a planning model needs a terminal value: `void value(ConstRef<latent_dim> z, Ref<1> v, "
                    "Workspace&, Rng&) const` (or `action_value(z, a, v, ws, rng)`)");
      static_assert(!HasActionValue<M> || HasPolicy<M>,
                    "bmpc: a planning model with `action_value` needs `policy(z, eps, PolicyQuery, a, ws)` for the "
                    "terminal action");
    }
  }
  return PlanningModel<M>;
}

}  // namespace bmpc
