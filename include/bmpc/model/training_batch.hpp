#pragma once
/// \file
/// \brief What an update consumes and reports: `TrainingBatch` (sampled by the replay
/// buffer), `ModelLosses` and `UpdateInfo`. Kept apart from the learner so that the
/// buffer does not depend on it.

#include "bmpc/core/dims.hpp"
#include "bmpc/core/error.hpp"
#include "bmpc/nn/tensor.hpp"

namespace bmpc {

/// \brief One training batch of `size` sequences of H + 1 steps, time-major: column
/// t · size + b holds step t of sequence b (docs/algorithm.md §6.3).
/// \tparam D the sizes
/// \tparam S scalar type
template <Dims D, typename S = float>
struct TrainingBatch {
  int horizon = 0;                     ///< H: model steps per sequence
  nn::Index size = 0;                  ///< sequences per batch
  nn::Batch<S, D.obs> obs;             ///< o_0..o_H: obs × (H + 1) · size
  nn::Batch<S, D.action> action;       ///< a_0..a_{H-1}: action × H · size
  nn::Batch<S, 1> reward;              ///< r_0..r_{H-1}: 1 × H · size
  nn::Batch<S, 1> terminated;          ///< d_0..d_{H-1}: 1 where the step a_t ended the episode in a terminal state
  nn::Batch<S, D.action> expert_mean;  ///< planner's μᴱ at o_t: action × H · size; NaN reads as 0
  nn::Batch<S, D.action> expert_std;   ///< planner's σᴱ at o_t: action × H · size; NaN reads as 1

  /// Sets horizon = `h`, size = `n` and resizes every batch to match.
  void resize(int h, nn::Index n) {
    horizon = h;
    size = n;
    obs.resize(D.obs, (h + 1) * n);
    action.resize(D.action, h * n);
    reward.resize(1, h * n);
    terminated.resize(1, h * n);
    expert_mean.resize(D.action, h * n);
    expert_std.resize(D.action, h * n);
  }
};

/// Throws SizeError unless `batch` is non-empty and every part has the columns of its
/// horizon and size (`terminated` too when `episodic`).
template <Dims D, typename S>
void check_training_batch(const TrainingBatch<D, S>& batch, bool episodic) {
  if (batch.horizon < 1 || batch.size < 1) throw SizeError("TrainingBatch: empty batch");
  const nn::Index n = nn::Index{batch.horizon} * batch.size;
  check_size("TrainingBatch.obs columns", (batch.horizon + 1) * batch.size, batch.obs.cols());
  check_size("TrainingBatch.action columns", n, batch.action.cols());
  check_size("TrainingBatch.reward columns", n, batch.reward.cols());
  check_size("TrainingBatch.expert_mean columns", n, batch.expert_mean.cols());
  check_size("TrainingBatch.expert_std columns", n, batch.expert_std.cols());
  if (episodic) check_size("TrainingBatch.terminated columns", n, batch.terminated.cols());
}

/// Losses of the model step (docs/algorithm.md §3.2), already weighted by ρ^t and averaged.
/// \tparam S scalar type
template <typename S>
struct ModelLosses {
  S consistency = 0;  ///< mean squared error of z_{t+1} against ẑ_{t+1} = encoder(o_{t+1})
  S reward = 0;       ///< cross-entropy of the reward logits against two-hot r_t
  S value = 0;        ///< cross-entropy of each value member against two-hot y_t, mean over members
  S termination = 0;  ///< binary cross-entropy of the termination head against d_t (episodic models)
  S total = 0;        ///< c_cons · consistency + c_rew · reward + c_val · value (+ c_term · termination)
};

/// Which kind of update to run (docs/algorithm.md §6.2).
enum class UpdatePhase {
  training,     ///< model step, policy step, target update; reanalysis on schedule
  pretraining,  ///< model step and target update only: no policy step, no reanalysis
};

/// What one update reports.
/// \tparam S scalar type
template <typename S>
struct UpdateInfo {
  ModelLosses<S> model;    ///< losses of the model step
  S model_grad_norm = 0;   ///< before clipping
  S policy_loss = 0;       ///< policy A's loss (imitation, docs/algorithm.md §4, or max-Q); 0 when not taken
  S policy_grad_norm = 0;  ///< before clipping
  S scale = 1;             ///< policy A's running scale after the update (of KL, or of Q for max-Q)
  S policy_std = 0;        ///< mean σ of the policy over the batch
  S policy_entropy = 0;    ///< mean -log p of the policy samples
  S kl = 0;                ///< mean KL(π ‖ expert), unscaled
  bool policy_updated = false;  ///< policy A's step was taken (finite loss and gradient)
  S policy_b_loss = 0;          ///< policy B's loss (two-policy models)
  bool policy_b_updated = false;  ///< policy B's step was taken
  bool skipped = false;    ///< a non-finite loss or gradient: nothing was changed
  bool policy_skipped = false;  ///< a policy step was attempted but its loss or gradient was not finite
};

}  // namespace bmpc
