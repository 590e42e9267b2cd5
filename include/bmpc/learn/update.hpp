#pragma once
/// \file
/// \brief `Learner::update`: the order of one update (docs/algorithm.md §3.4,
/// docs/recipes.md §4) over the learner's terms, shards and communicator; and the names
/// of the learner's state in checkpoints. Included by bmpc/learn/learner.hpp.

#include "bmpc/learn/learner.hpp"

namespace bmpc {

template <Dims D, typename S>
UpdateInfo<S> Learner<D, S>::update(const TrainingBatch<D, S>& batch, UpdatePhase phase, Noise noise) {
  check_batch(batch);
  const int h = batch.horizon;
  const Index b = batch.size;
  const Index n = Index{h} * b;
  UpdateInfo<S> info;
  // The update's randomness is drawn here, in one order whatever the shards: the value
  // targets' policy noise of every imagined step and their pair of members, then the
  // imitating policies' noise; after the model step, each max-Q policy's noise and pair.
  const int td_steps = TdTerm::steps(config_);
  td_eps_.resize(action_dim, td_steps * n);
  if (noise.td != nullptr) check_size("update: noise.td columns", n, noise.td->cols());
  for (int k = 0; k < td_steps; ++k) {
    if (k == 0 && noise.td != nullptr) td_eps_.leftCols(n) = *noise.td;
    else rng_.fill_normal(td_eps_.middleCols(k * n, n).data(), n * action_dim);
  }
  const MemberPair td_pair = noise.pair_td != nullptr ? *noise.pair_td : draw_pair(num_q, rng_);
  std::array<bool, num_policies> takes{}, imitates{};
  for (int k = 0; k < num_policies; ++k) {
    imitates[k] = objective(k) == PolicyObjective::imitation;
    takes[k] = !(phase == UpdatePhase::pretraining && imitates[k]);
    if (takes[k] && imitates[k]) policy_noise(k, n, noise);
    // A max-Q policy's noise is taken after the model step: its size is checked now.
    const auto* fixed = k == 0 ? noise.policy : noise.policy_b;
    if (takes[k] && !imitates[k] && fixed != nullptr) check_size("update: policy noise columns", n + b, fixed->cols());
  }

  // Every shard: value targets, model loss and gradients, and the imitating policies'
  // forward, which reads only the rollout latents from before the model step and the
  // policy's own weights, so that its running-scale values join the model's reduction.
  const int shards = shards_.prepare(b, config_.value_dropout != 0.0, rng_, [this](Shard& sh) { size_shard(sh); });
  // One shard reads the update's own batch and noise; several read their copied slices.
  const auto batch_of = [&](const Shard& sh) -> const TrainingBatch<D, S>& { return shards == 1 ? batch : sh.batch; };
  const auto policy_eps_of = [&](const Shard& sh, int k) -> const Batch<action_dim>& {
    return shards == 1 ? *policy_eps_[k] : sh.policy_eps[k];
  };
  shards_.run(shards, [&](Shard& sh) {
    if (shards > 1) {
      learn::take_sequences(batch, sh.first, sh.size, sh.batch);
      learn::take_columns(td_eps_, td_steps * h, b, sh.first, sh.size, sh.td_eps);
    }
    td_targets_on(sh, batch_of(sh), shards == 1 ? td_eps_ : sh.td_eps, td_pair);
    sh.losses = model_forward_on(sh, batch_of(sh));
    model_backward_on(sh, batch_of(sh));
    for (int k = 0; k < num_policies; ++k) {
      if (!takes[k] || !imitates[k]) continue;
      if (shards > 1) learn::take_columns(*policy_eps_[k], h, b, sh.first, sh.size, sh.policy_eps[k]);
      ImitationTerm::forward(model_, k, sh.trace.zs.leftCols(h * sh.size), batch_of(sh).expert_mean,
                             batch_of(sh).expert_std, policy_eps_of(sh, k), trace_of(sh, k), sh.policy[k], *sh.rng);
    }
  });
  // Σ_s weight_s · loss_s; one shard has weight 1, which is exact.
  for (int s = 0; s < shards; ++s) {
    const Shard& sh = shards_[s];
    info.model.consistency += sh.weight * sh.losses.consistency;
    info.model.reward += sh.weight * sh.losses.reward;
    info.model.value += sh.weight * sh.losses.value;
    info.model.termination += sh.weight * sh.losses.termination;
    info.model.total += sh.weight * sh.losses.total;
  }
  if (shards > 1) {
    shards_.reduce(shards, [](Shard& sh) -> nn::Arena<S>& { return sh.grads; });
    if (model_.config().episodic) shards_.reduce(shards, [](Shard& sh) -> nn::Arena<S>& { return sh.termination_grads; });
  }
  // Several ranks (docs/distributed.md): the mean of their gradients and losses, before
  // the norm, the clip and the finiteness check, so that every rank takes the same step;
  // in the same message, every rank's running-scale values of the imitating policies.
  std::array<S, 5> losses{info.model.consistency, info.model.reward, info.model.value, info.model.termination,
                          info.model.total};
  std::array<std::span<S>, num_policies> scale_values{};
  int gathers = 0;
  for (int k = 0; k < num_policies; ++k) {
    if (takes[k] && imitates[k]) scale_values[gathers++] = gather_scale_values(k, shards, b);
  }
  const std::array means{span_of(model_grads()), span_of(termination_grads()), std::span<S>(losses)};
  comm_->reduce<S>(means, std::span<const std::span<S>>(scale_values.data(), gathers), packed_);
  info.model = {losses[0], losses[1], losses[2], losses[3], losses[4]};
  const S norm = nn::global_norm<S>({model_grads(), termination_grads()});
  info.model_grad_norm = norm;
  if (!std::isfinite(info.model.total) || !std::isfinite(norm)) {
    info.skipped = true;
    return info;
  }
  model_step(norm);

  // The policies' losses and gradients: imitation from the values gathered above,
  // max-Q after a forward against the post-step Q (docs/recipes.md §3.4).
  struct PolicyStats {
    std::array<S, 4> values{};  // averaged over the ranks as one span
    S& loss() noexcept { return values[0]; }
    S& sigma() noexcept { return values[1]; }    // mean σ
    S& entropy() noexcept { return values[2]; }  // mean −log p
    S& kl() noexcept { return values[3]; }
  };
  std::array<PolicyStats, num_policies> stats{};
  for (int k = 0; k < num_policies; ++k) {
    if (!takes[k]) continue;
    if (imitates[k]) {
      trace_of(shards_[0], k).scale_step = state(k).scale.update(scale_values_[k].data(), scale_values_[k].size());
    } else if constexpr (q_value) {
      policy_noise(k, n + b, noise);
      const MemberPair pair = noise.pair_pi != nullptr ? *noise.pair_pi : draw_pair(num_q, rng_);
      shards_.run(shards, [&](Shard& sh) {
        if (shards > 1) learn::take_columns(*policy_eps_[k], h + 1, b, sh.first, sh.size, sh.policy_eps[k]);
        learn::MaxQ<D, S>::forward(model_, value_train_, k, sh.trace.zs, policy_eps_of(sh, k), pair, trace_of(sh, k),
                                   sh.policy[k], sh.q, *sh.rng);
      });
      const std::span<S> values = gather_scale_values(k, shards, b);
      comm_->reduce<S>({}, std::span<const std::span<S>>(&values, 1), packed_);
      trace_of(shards_[0], k).scale_step = state(k).scale.update(values.data(), values.size());
    }
    const S scale = state(k).scale.value();
    shards_.run(shards, [&](Shard& sh) {
      PolicyTrace& tr = trace_of(sh, k);
      if (imitates[k]) {
        sh.policy_loss = ImitationTerm::loss(config_, scale, sh.size, tr);
        ImitationTerm::backward(model_, k, config_, scale, sh.size, batch_of(sh).expert_mean, batch_of(sh).expert_std,
                                tr, sh.policy[k]);
      } else if constexpr (q_value) {
        sh.policy_loss = learn::MaxQ<D, S>::loss(config_, scale, sh.size, tr);
        learn::MaxQ<D, S>::backward(model_, value_train_, k, config_, scale, sh.size, tr, sh.policy[k], sh.q);
      }
    });
    for (int s = 0; s < shards; ++s) {
      const Shard& sh = shards_[s];
      const PolicyTrace& tr = trace_of(sh, k);
      stats[k].loss() += sh.weight * sh.policy_loss;
      stats[k].sigma() += sh.weight * tr.pi_std.mean();
      stats[k].entropy() += sh.weight * -tr.log_prob_c.mean();
      if (imitates[k]) stats[k].kl() += sh.weight * tr.kl.mean();
    }
    if (shards > 1) shards_.reduce(shards, [k](Shard& sh) -> nn::Arena<S>& { return sh.policy[k].grads; });
  }
  // Every policy's gradients and statistics, averaged over the ranks in one message.
  std::array<std::span<S>, 2 * num_policies> policy_means{};
  int parts = 0;
  for (int k = 0; k < num_policies; ++k) {
    if (!takes[k]) continue;
    policy_means[parts++] = span_of(policy_grads(k));
    policy_means[parts++] = std::span<S>(stats[k].values);
  }
  if (parts > 0) comm_->reduce<S>(std::span<const std::span<S>>(policy_means.data(), parts), {}, packed_);
  for (int k = 0; k < num_policies; ++k) {
    if (!takes[k]) continue;
    const S loss = stats[k].loss();
    const S pi_norm = nn::global_norm<S>({policy_grads(k)});
    const bool finite = std::isfinite(loss) && std::isfinite(pi_norm);
    if (finite) policy_step(k, pi_norm);
    else info.policy_skipped = true;
    if (k == 0) {
      info.policy_loss = loss;
      info.policy_grad_norm = pi_norm;
      info.policy_updated = finite;
      info.policy_std = stats[k].sigma();
      info.policy_entropy = stats[k].entropy();
      info.kl = stats[k].kl();
    } else {
      info.policy_b_loss = loss;
      info.policy_b_updated = finite;
    }
  }
  update_target();
  info.scale = state(0).scale.value();
  return info;
}

template <Dims D, typename S>
template <typename Self, typename V>
void Learner<D, S>::visit_state_of(Self& self, V& v) {
  v.tensor("learner.target_value", state::span(self.target_value_), Check::finite, Kind::trainable);
  auto adam = [&](auto& a, const char* m, const char* sq, const char* step) {
    v.tensor(m, state::span(a.exp_avg), Check::finite, Kind::trainable);
    v.tensor(sq, state::span(a.exp_avg_sq), Check::non_negative, Kind::trainable);
    v.tensor(step, state::one(a.step), Check::count, Kind::trainable);
  };
  adam(self.encoder_adam_, "learner.adam.encoder.m", "learner.adam.encoder.v", "learner.adam.encoder.step");
  adam(self.rest_adam_, "learner.adam.rest.m", "learner.adam.rest.v", "learner.adam.rest.step");
  if (self.model_.config().episodic) {
    adam(self.termination_adam_, "learner.adam.termination.m", "learner.adam.termination.v",
         "learner.adam.termination.step");
  }
  adam(self.policies_[0].adam, "learner.adam.policy.m", "learner.adam.policy.v", "learner.adam.policy.step");
  v.tensor("learner.scale", state::one(self.policies_[0].scale.storage()), Check::positive, Kind::trainable);
  if constexpr (num_policies == 2) {
    adam(self.policies_[1].adam, "learner.adam.policy_b.m", "learner.adam.policy_b.v", "learner.adam.policy_b.step");
    v.tensor("learner.scale_b", state::one(self.policies_[1].scale.storage()), Check::positive, Kind::trainable);
  }
  v.generator("learner.rng", self.rng_);
}

}  // namespace bmpc
