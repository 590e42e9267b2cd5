#pragma once
// A hand-written PlanningModel with a known optimum: the latent is the observation,
// which holds the target action a*; the state never changes; every step earns
// r = -scale · ‖a - a*‖², the terminal value is 0, and the policy prior is a fixed
// action (it ignores its noise), so policy trajectories are recognisable.

#include "bmpc/math/random.hpp"
#include "bmpc/nn/tensor.hpp"
#include "bmpc/planning/model_concept.hpp"

namespace bmpc::test {

template <int A, typename S = double>
struct QuadraticModel {
  using Scalar = S;
  static constexpr int obs_dim = A;
  static constexpr int action_dim = A;
  static constexpr int latent_dim = A;
  struct Workspace {};

  S scale = 1;
  Eigen::Matrix<S, A, 1> policy_action = Eigen::Matrix<S, A, 1>::Zero();

  Workspace make_workspace(nn::Index) const { return {}; }
  double discount() const noexcept { return 0.99; }
  void encode(nn::ConstBatchRef<S, A> obs, nn::BatchRef<S, A> z, Workspace&) const noexcept { z = obs; }
  void next(nn::ConstBatchRef<S, A> z, nn::ConstBatchRef<S, A>, nn::BatchRef<S, A> z_next,
            Workspace&) const noexcept {
    z_next = z;
  }
  void reward(nn::ConstBatchRef<S, A> z, nn::ConstBatchRef<S, A> a, nn::BatchRef<S, 1> r,
              Workspace&) const noexcept {
    r = -scale * (a - z).colwise().squaredNorm();
  }
  void value(nn::ConstBatchRef<S, A>, nn::BatchRef<S, 1> v, Workspace&, Rng&) const noexcept {
    v.setZero();
  }
  void policy(nn::ConstBatchRef<S, A> z, nn::ConstBatchRef<S, A>, PolicyQuery, nn::BatchRef<S, A> action,
              Workspace&) const noexcept {
    for (nn::Index j = 0; j < z.cols(); ++j) action.col(j) = policy_action;
  }
};

}  // namespace bmpc::test
