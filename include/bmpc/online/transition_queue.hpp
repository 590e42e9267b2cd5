#pragma once
/// \file
/// \brief The actor's records on their way to the learner (docs/online.md): one
/// Transition per environment step, in a bounded single-producer single-consumer ring
/// that neither side ever waits on or allocates in.

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <new>
#include <vector>

#include "bmpc/core/dims.hpp"
#include "bmpc/core/error.hpp"
#include "bmpc/env/environment.hpp"

namespace bmpc::online {

/// What a Transition tells the learner about its episode.
enum class Mark : std::uint8_t {
  step,   ///< a step of the episode
  last,   ///< the episode's last step: the learner stores the episode after it
  abort,  ///< the step produced a non-finite value: the episode is dropped (the step still counts)
  drop,   ///< no step: the episode is dropped (its reset was not finite, or it was cut short)
};

/// \brief One environment step as the actor recorded it: s_t, a_t, r_t and s_{t+1}, the
/// plan's expert (μᴱ, σᴱ, Gᴱ; NaN when plans are not stored) and where it belongs. Each
/// record carries its s_t, so that a record the full queue refused leaves a gap the
/// learner can see and cut the episode at, rather than a corrupt episode.
template <Dims D>
struct Transition {
  std::int64_t step = 0;        ///< the run's step count before this step (the update schedule's clock)
  std::uint64_t episode = 0;    ///< the actor's episode number
  std::int64_t t = 0;           ///< the step's index within its episode (0: the first)
  Observation<D.obs> obs;       ///< s_t
  ActionVector<D.action> action;  ///< a_t, the action applied
  ActionVector<D.action> mean;    ///< the plan's mean μᴱ (NaN when not stored)
  ActionVector<D.action> std;     ///< the plan's std σᴱ (NaN when not stored)
  float value = 0;              ///< the plan's value Gᴱ (NaN when not stored)
  float reward = 0;             ///< r_t
  Observation<D.obs> next;      ///< s_{t+1}
  bool terminated = false;      ///< s_{t+1} is a terminal state
  Mark mark = Mark::step;       ///< step, last or abort
};

/// \brief A bounded single-producer single-consumer ring: one thread pushes (the actor),
/// one pops (the learner). Both are wait-free and allocation-free; a push into a full
/// ring fails and is counted (the documented policy: the newest record is dropped, and
/// the learner cuts its episode at the gap).
template <typename T>
class SpscQueue {
 public:
  /// Holds up to `capacity` (≥ 1) items.
  explicit SpscQueue(std::size_t capacity) : slots_(check(capacity) + 1) {}

  /// Appends `item` (producer only); false, counted in dropped(), when the ring is full.
  bool try_push(const T& item) noexcept {
    const std::size_t tail = tail_.load(std::memory_order_relaxed);
    const std::size_t next = tail + 1 == slots_.size() ? 0 : tail + 1;
    if (next == head_.load(std::memory_order_acquire)) {
      dropped_.fetch_add(1, std::memory_order_relaxed);
      return false;
    }
    slots_[tail] = item;
    tail_.store(next, std::memory_order_release);
    pushed_.fetch_add(1, std::memory_order_release);
    signal();
    return true;
  }

  /// Takes the oldest item into `out` (consumer only); false when the ring is empty.
  bool try_pop(T& out) noexcept {
    const std::size_t head = head_.load(std::memory_order_relaxed);
    if (head == tail_.load(std::memory_order_acquire)) return false;
    out = slots_[head];
    head_.store(head + 1 == slots_.size() ? 0 : head + 1, std::memory_order_release);
    popped_.fetch_add(1, std::memory_order_release);
    return true;
  }

  /// Blocks the consumer until a push or wake() after the moment `seen` was read from
  /// signals() (returns at once if one came since).
  void wait(std::uint32_t seen) const noexcept { signals_.wait(seen, std::memory_order_acquire); }
  /// The wake-up counter to pass to wait(), read before looking at the ring.
  std::uint32_t signals() const noexcept { return signals_.load(std::memory_order_acquire); }
  /// Wakes a waiting consumer (e.g. to make it see a stop request).
  void wake() noexcept { signal(); }

  /// Items the ring holds (exact for either side's own view, approximate for others).
  std::size_t size() const noexcept {
    const std::size_t head = head_.load(std::memory_order_acquire), tail = tail_.load(std::memory_order_acquire);
    return tail >= head ? tail - head : tail + slots_.size() - head;
  }
  /// The most items it holds.
  std::size_t capacity() const noexcept { return slots_.size() - 1; }
  /// Items pushed so far.
  std::uint64_t pushed() const noexcept { return pushed_.load(std::memory_order_acquire); }
  /// Items popped so far.
  std::uint64_t popped() const noexcept { return popped_.load(std::memory_order_acquire); }
  /// Pushes refused because the ring was full.
  std::uint64_t dropped() const noexcept { return dropped_.load(std::memory_order_relaxed); }

 private:
  static std::size_t check(std::size_t capacity) {
    if (capacity < 1) throw ConfigError("online queue: the capacity must be at least 1");
    return capacity;
  }
  void signal() noexcept {
    signals_.fetch_add(1, std::memory_order_release);
    signals_.notify_one();
  }

  std::vector<T> slots_;  // one more than the capacity: head == tail means empty
  alignas(64) std::atomic<std::size_t> head_{0};
  alignas(64) std::atomic<std::size_t> tail_{0};
  alignas(64) std::atomic<std::uint64_t> pushed_{0};
  std::atomic<std::uint64_t> dropped_{0};
  alignas(64) std::atomic<std::uint64_t> popped_{0};
  alignas(64) std::atomic<std::uint32_t> signals_{0};
};

/// The queue of an agent's transitions.
template <Dims D>
using TransitionQueue = SpscQueue<Transition<D>>;

}  // namespace bmpc::online
