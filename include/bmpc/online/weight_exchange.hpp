#pragma once
/// \file
/// \brief The learner's weights on their way to the actor (docs/online.md): a triple
/// buffer of inference models. The learner copies into a slot of its own and swaps it
/// in; the actor swaps the newest complete one out, between plans. Neither side ever
/// waits for the other: the one shared step is an atomic exchange of a slot index.

#include <array>
#include <atomic>
#include <cstdint>

namespace bmpc::online {

/// \brief Three copies of a model `M` (an inference model with copy_parameters_from):
/// one the actor plans with, one the learner fills, and the newest complete one between
/// them. Single writer (publish), single reader (acquire).
template <typename M>
class WeightExchange {
 public:
  /// Three copies of `initial` (its parameters are version 0).
  explicit WeightExchange(const M& initial) : slots_{initial, initial, initial} {}

  WeightExchange(const WeightExchange&) = delete;
  WeightExchange& operator=(const WeightExchange&) = delete;

  /// Learner: makes a copy of `model`'s parameters the newest complete snapshot, as
  /// `version` (e.g. the learner's update count). Allocates nothing.
  void publish(const M& model, std::int64_t version) noexcept {
    slots_[back_].copy_parameters_from(model);
    versions_[back_] = version;
    back_ = middle_.exchange(back_ | fresh, std::memory_order_acq_rel) & index;
    published_.store(version, std::memory_order_release);
  }

  /// Actor: takes the newest complete snapshot if one came since the last call (true);
  /// call it between plans only, so that a plan sees one model throughout.
  bool acquire() noexcept {
    if ((middle_.load(std::memory_order_acquire) & fresh) == 0) return false;
    front_ = middle_.exchange(front_, std::memory_order_acq_rel) & index;
    return true;
  }

  /// Actor: the model to plan with (the snapshot taken by the latest acquire()).
  const M& current() const noexcept { return slots_[front_]; }
  /// Actor: the version of current().
  std::int64_t current_version() const noexcept { return versions_[front_]; }
  /// The newest version published (any thread).
  std::int64_t published_version() const noexcept { return published_.load(std::memory_order_acquire); }

 private:
  static constexpr unsigned index = 3, fresh = 4;  // a slot index and the "not yet taken" bit

  std::array<M, 3> slots_;
  std::array<std::int64_t, 3> versions_{};
  unsigned front_ = 0;                 // the actor's
  unsigned back_ = 1;                  // the learner's
  std::atomic<unsigned> middle_{2};    // the newest complete snapshot, with `fresh`
  std::atomic<std::int64_t> published_{0};
};

}  // namespace bmpc::online
