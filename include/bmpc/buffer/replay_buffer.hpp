#pragma once
/// \file
/// \brief The replay buffer (docs/algorithm.md §5, §6.3): whole episodes in a
/// preallocated ring of records, episode-aware sampling of H + 1-step windows,
/// write-back of reanalysed expert distributions by record index, and the buffer's
/// own checkpoint sections.

#include <Eigen/Core>
#include <cmath>
#include <cstdint>
#include <deque>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "bmpc/core/error.hpp"
#include "bmpc/core/state_entry.hpp"
#include "bmpc/io/checkpoint.hpp"
#include "bmpc/math/random.hpp"
#include "bmpc/model/training_batch.hpp"
#include "bmpc/nn/tensor.hpp"

namespace bmpc {

/// \brief One finished episode of T steps as T + 1 records: record 0 holds the reset
/// observation (action, reward, termination flag and expert NaN); record i > 0 holds
/// the observation after step i, the action taken, the reward received and whether the
/// episode terminated at step i (only the last record may), and the plan's (mean a*,
/// std σ₀, value G*) computed at the previous observation (NaN for random actions or
/// when no plan is stored).
/// \tparam ObsDim observation size
/// \tparam ActionDim action size
template <int ObsDim, int ActionDim>
struct Episode {
  /// \var obs
  /// Observations: obs × records.
  /// \var action
  /// Action taken at each step: action × records.
  /// \var expert_mean
  /// The plan's mean a*: action × records.
  /// \var expert_std
  /// The plan's std σ₀: action × records.
  /// \var reward
  /// Reward received at each step: 1 × records.
  /// \var expert_value
  /// The plan's value G*: 1 × records.
  /// \var terminated
  /// 1 when the step ended the episode in a terminal state, else 0: 1 × records.
  nn::Batch<float, ObsDim> obs;
  nn::Batch<float, ActionDim> action, expert_mean, expert_std;
  nn::Batch<float, 1> reward, expert_value, terminated;

  /// Records held: T + 1 after T steps, 0 before begin().
  nn::Index records() const noexcept { return obs.cols(); }

  /// Starts the episode with its reset observation.
  void begin(const Eigen::Matrix<float, ObsDim, 1>& first) {
    resize(1);
    obs.col(0) = first;
    mark_missing(0);
  }

  /// Appends the record of one step (`done`: it ended the episode in a terminal state).
  void append(const Eigen::Matrix<float, ObsDim, 1>& next_obs, const Eigen::Matrix<float, ActionDim, 1>& a,
              float r, const Eigen::Matrix<float, ActionDim, 1>& mean,
              const Eigen::Matrix<float, ActionDim, 1>& std, float value, bool done = false) {
    const nn::Index i = records();
    if (i == 0) throw Error("Episode::append: call begin() first");
    resize(i + 1);
    obs.col(i) = next_obs;
    action.col(i) = a;
    reward(0, i) = r;
    expert_mean.col(i) = mean;
    expert_std.col(i) = std;
    expert_value(0, i) = value;
    terminated(0, i) = done ? 1.0f : 0.0f;
  }

  /// Removes every record; begin() starts the next episode.
  void clear() { resize(0); }

 private:
  void resize(nn::Index n) {
    obs.conservativeResize(ObsDim, n);
    action.conservativeResize(ActionDim, n);
    expert_mean.conservativeResize(ActionDim, n);
    expert_std.conservativeResize(ActionDim, n);
    reward.conservativeResize(1, n);
    expert_value.conservativeResize(1, n);
    terminated.conservativeResize(1, n);
  }
  void mark_missing(nn::Index i) {
    constexpr float nan = std::numeric_limits<float>::quiet_NaN();
    action.col(i).setConstant(nan);
    expert_mean.col(i).setConstant(nan);
    expert_std.col(i).setConstant(nan);
    reward(0, i) = nan;
    expert_value(0, i) = nan;
    terminated(0, i) = nan;
  }
};

/// \brief A ring of `capacity` records holding whole episodes, oldest evicted first.
/// \tparam ObsDim observation size
/// \tparam ActionDim action size
template <int ObsDim, int ActionDim>
class ReplayBuffer {
 public:
  using Index = nn::Index;  ///< record counts and ring positions

  /// Where an episode lives: its first record's ring position and its record count.
  struct Span {
    Index start;       ///< ring position of the first record
    Index length;      ///< records in the episode
    std::uint64_t id;  ///< 0, 1, 2, … in the order episodes were added
  };

  /// Preallocates `capacity` records (at least 2; ConfigError otherwise).
  explicit ReplayBuffer(Index capacity) : capacity_(capacity) {
    if (capacity < 2) throw ConfigError("ReplayBuffer: capacity must be at least 2 records");
    // Zeroed: records not yet written are saved in checkpoints too, and must not be
    // whatever the allocator left there.
    obs_.setZero(ObsDim, capacity);
    action_.setZero(ActionDim, capacity);
    mean_.setZero(ActionDim, capacity);
    std_.setZero(ActionDim, capacity);
    reward_.setZero(1, capacity);
    value_.setZero(1, capacity);
    terminated_.setZero(1, capacity);
  }

  /// Records the ring can hold.
  Index capacity() const noexcept { return capacity_; }
  /// Records held.
  Index size() const noexcept { return used_; }
  /// Episodes held.
  Index num_episodes() const noexcept { return static_cast<Index>(episodes_.size()); }
  /// The episodes held, oldest first.
  const std::deque<Span>& episodes() const noexcept { return episodes_; }
  /// Episodes added so far, evicted ones included.
  std::uint64_t episodes_added() const noexcept { return next_id_; }

  /// Stores a finished episode, evicting the oldest whole episodes it would overwrite.
  void add(const Episode<ObsDim, ActionDim>& episode) {
    const Index n = episode.records();
    if (n < 2) throw SizeError("ReplayBuffer::add: an episode needs at least one step");
    if (n > capacity_) {
      throw SizeError("ReplayBuffer::add: an episode of " + std::to_string(n) +
                      " records does not fit a buffer of " + std::to_string(capacity_));
    }
    while (used_ + n > capacity_) {
      used_ -= episodes_.front().length;
      episodes_.pop_front();
    }
    for (Index i = 0; i < n; ++i) {
      const Index r = (head_ + i) % capacity_;
      obs_.col(r) = episode.obs.col(i);
      action_.col(r) = episode.action.col(i);
      mean_.col(r) = episode.expert_mean.col(i);
      std_.col(r) = episode.expert_std.col(i);
      reward_(0, r) = episode.reward(0, i);
      value_(0, r) = episode.expert_value(0, i);
      terminated_(0, r) = episode.terminated(0, i);
    }
    episodes_.push_back(Span{head_, n, next_id_++});
    head_ = (head_ + n) % capacity_;
    used_ += n;
  }

  /// Samples `batch.size` windows of H + 1 consecutive records, each inside one episode
  /// (an episode drawn uniformly, then a uniform start): o_t from record t, a_t, r_t,
  /// d_t and the expert (μᴱ, σᴱ)_t from record t + 1; missing experts read as N(0, 1). Writes
  /// the ring position of every record used to `records` ((H + 1) × size).
  template <Dims D>
  void sample(int horizon, Index size, Rng& rng, TrainingBatch<D, float>& batch,
              Eigen::Matrix<Index, Eigen::Dynamic, Eigen::Dynamic>& records) const {
    static_assert(D.obs == ObsDim && D.action == ActionDim,
                  "bmpc::ReplayBuffer::sample: the batch's Dims differ from the buffer's sizes");
    const Index window = horizon + 1;
    bool any = false;
    for (const Span& s : episodes_) any = any || s.length >= window;
    if (!any) throw Error("ReplayBuffer::sample: no stored episode is long enough for the horizon");
    batch.resize(horizon, size);
    records.resize(window, size);
    for (Index b = 0; b < size; ++b) {
      const Span* span = nullptr;
      do {
        span = &episodes_[static_cast<std::size_t>(rng.below(episodes_.size()))];
      } while (span->length < window);
      const Index offset = static_cast<Index>(rng.below(static_cast<std::uint64_t>(span->length - window + 1)));
      for (Index t = 0; t < window; ++t) records(t, b) = (span->start + offset + t) % capacity_;
      for (Index t = 0; t <= horizon; ++t) batch.obs.col(t * size + b) = obs_.col(records(t, b));
      for (Index t = 0; t < horizon; ++t) {
        const Index r = records(t + 1, b);
        const Index j = t * size + b;
        batch.action.col(j) = action_.col(r);
        batch.reward(0, j) = reward_(0, r);
        batch.terminated(0, j) = terminated_(0, r);
        for (int i = 0; i < ActionDim; ++i) {
          const float m = mean_(i, r), s = std_(i, r);
          const bool missing = std::isnan(m) || std::isnan(s);
          batch.expert_mean(i, j) = missing ? 0.0f : m;
          batch.expert_std(i, j) = missing ? 1.0f : s;
        }
      }
    }
  }

  /// A copy of one stored episode (its records in order).
  Episode<ObsDim, ActionDim> episode(const Span& span) const {
    Episode<ObsDim, ActionDim> e;
    e.begin(obs_.col(span.start));
    for (Index i = 1; i < span.length; ++i) {
      const Index r = (span.start + i) % capacity_;
      e.append(obs_.col(r), action_.col(r), reward_(0, r), mean_.col(r), std_.col(r), value_(0, r),
               terminated_(0, r) == 1.0f);
    }
    return e;
  }

  /// Replaces the expert stored at ring position `record` (reanalysis write-back).
  void write_expert(Index record, const Eigen::Ref<const Eigen::Matrix<float, ActionDim, 1>>& mean,
                    const Eigen::Ref<const Eigen::Matrix<float, ActionDim, 1>>& std, float value) {
    if (record < 0 || record >= capacity_) throw SizeError("ReplayBuffer::write_expert: record out of range");
    mean_.col(record) = mean;
    std_.col(record) = std;
    value_(0, record) = value;
  }

  // Read access to one record (tests, checkpoints).
  /// Observation at ring position `r` (0 ≤ r < capacity).
  auto observation(Index r) const { return obs_.col(r); }
  /// Action at ring position `r` (NaN for a reset record).
  auto action(Index r) const { return action_.col(r); }
  /// Reward at ring position `r` (NaN for a reset record).
  float reward(Index r) const { return reward_(0, r); }
  /// Expert mean a* at ring position `r` (NaN when missing).
  auto expert_mean(Index r) const { return mean_.col(r); }
  /// Expert std σ₀ at ring position `r` (NaN when missing).
  auto expert_std(Index r) const { return std_.col(r); }
  /// Expert value G* at ring position `r` (NaN when missing).
  float expert_value(Index r) const { return value_(0, r); }
  /// Termination flag at ring position `r` (NaN for a reset record).
  float terminated(Index r) const { return terminated_(0, r); }

  /// The records as state entries "buffer.<block>" (docs/design.md, "State"): any
  /// value, as reset records and missing experts hold NaN; invalid_records() says what
  /// they mean. Only the checkpoint visitors see them: the buffer is no trainable state,
  /// and every process keeps its own.
  template <typename V>
  void visit_state(V&& v) {
    visit_state_of(*this, v);
  }
  /// The records, read only.
  template <typename V>
  void visit_state(V&& v) const {
    visit_state_of(*this, v);
  }

  /// Writes the buffer's checkpoint sections: "buffer.<block>" for the records and
  /// "buffer.state" for the ring's bookkeeping.
  void write_sections(io::CheckpointWriter& out) const {
    io::write_state(out, *this);
    std::vector<std::int64_t> book{capacity_, head_, used_, static_cast<std::int64_t>(next_id_)};
    for (const Span& e : episodes_) {
      book.push_back(e.start);
      book.push_back(e.length);
      book.push_back(static_cast<std::int64_t>(e.id));
    }
    out.add_values("buffer.state", book.data(), book.size());
  }

  /// \brief Reads and validates the sections write_sections() wrote, into a new buffer of
  /// `capacity` records: a stored ring of another capacity (a run of another length) is
  /// refilled oldest episode first, evicting as usual. Returns nothing when the file has
  /// no buffer; throws CheckpointError when its buffer is inconsistent or holds an
  /// episode longer than `capacity`.
  static std::optional<ReplayBuffer> read_sections(const io::CheckpointReader& in, Index capacity) {
    if (!in.has("buffer.state")) return std::nullopt;
    const std::size_t book_size = in.size_of("buffer.state") / sizeof(std::int64_t);
    if (in.size_of("buffer.state") % sizeof(std::int64_t) != 0 || book_size < 4 || (book_size - 4) % 3 != 0) {
      in.fail("malformed section 'buffer.state'");
    }
    std::vector<std::int64_t> book(book_size);
    in.read_values("buffer.state", book.data(), book_size);
    // The stored capacity must match the reward section before the ring is allocated
    // (which bounds it by the file's size); check_state then checks every record section.
    const std::int64_t stored_capacity = book[0];
    const std::size_t records = in.size_of("buffer.reward") / sizeof(float);
    if (stored_capacity < 2 || static_cast<std::size_t>(stored_capacity) != records) {
      in.fail("its replay buffer capacity is invalid");
    }
    State state;
    state.head = book[1];
    state.used = book[2];
    state.next_id = static_cast<std::uint64_t>(book[3]);
    for (std::size_t i = 4; i < book_size; i += 3) {
      state.episodes.push_back({book[i], book[i + 1], static_cast<std::uint64_t>(book[i + 2])});
    }
    if (const char* why = invalid_state(state, stored_capacity)) {
      in.fail(std::string("the replay buffer's episode table is inconsistent: ") + why);
    }
    ReplayBuffer stored(stored_capacity);
    io::check_state(in, stored);
    io::read_state(in, stored);
    stored.set_state(state);
    if (const char* why = stored.invalid_records()) in.fail(std::string("its replay buffer is unusable: ") + why);
    if (stored.capacity() == capacity) return stored;
    ReplayBuffer resized(capacity);
    for (const auto& span : stored.episodes()) {
      if (span.length > capacity) {
        in.fail("a stored episode of " + std::to_string(span.length) + " records does not fit this agent's buffer of " +
                std::to_string(capacity));
      }
      resized.add(stored.episode(span));
    }
    return resized;
  }
  /// The ring's bookkeeping, for checkpoints.
  struct State {
    /// \var head
    /// Next ring position to write.
    /// \var used
    /// Records held by stored episodes.
    Index head = 0, used = 0;
    std::uint64_t next_id = 0;   ///< id of the next episode added
    std::deque<Span> episodes;   ///< the episodes held, oldest first
  };
  /// A copy of the ring's bookkeeping.
  State state() const { return State{head_, used_, next_id_, episodes_}; }
  /// Why `s` cannot be the bookkeeping of a ring of `capacity` records, or nullptr when
  /// it can: the episodes are contiguous in ring order, oldest first, end at the head,
  /// have at least two records each, increasing ids below next_id, and `used` in all.
  static const char* invalid_state(const State& s, Index capacity) {
    if (capacity < 2) return "the capacity is below 2 records";
    if (s.head < 0 || s.head >= capacity) return "the head is outside the ring";
    Index total = 0;
    for (std::size_t k = 0; k < s.episodes.size(); ++k) {
      const Span& e = s.episodes[k];
      if (e.start < 0 || e.start >= capacity) return "an episode starts outside the ring";
      if (e.length < 2 || e.length > capacity - total) return "the episode lengths do not fit the ring";
      total += e.length;
      const Span* next = k + 1 < s.episodes.size() ? &s.episodes[k + 1] : nullptr;
      const Index end = (e.start + e.length) % capacity;
      if (next != nullptr ? next->start != end : end != s.head) return "the episodes are not contiguous";
      if (next != nullptr ? next->id <= e.id : e.id >= s.next_id) return "the episode ids are not increasing";
    }
    if (total != s.used) return "the record count differs from the episodes' lengths";
    return nullptr;
  }
  /// Restores bookkeeping taken by state(); the records come via visit_state.
  /// Throws Error (and changes nothing) when invalid_state() rejects it.
  void set_state(const State& s) {
    if (const char* why = invalid_state(s, capacity_)) throw Error(std::string("ReplayBuffer::set_state: ") + why);
    head_ = s.head;
    used_ = s.used;
    next_id_ = s.next_id;
    episodes_ = s.episodes;
  }
  /// Why the stored records are unusable, or nullptr: every observation is finite, and
  /// so are the actions and rewards of every step (reset records hold NaN there); the
  /// termination flags are 0 or 1, and 1 only on an episode's last record; an expert is
  /// missing (NaN) or finite with a positive std.
  const char* invalid_records() const {
    for (const Span& e : episodes_) {
      for (Index i = 0; i < e.length; ++i) {
        const Index r = (e.start + i) % capacity_;
        if (!obs_.col(r).allFinite()) return "an observation is not finite";
        if (i == 0) continue;
        if (!(action_.col(r).allFinite() && std::isfinite(reward_(0, r)))) return "an action or reward is not finite";
        const float d = terminated_(0, r);
        if (!(d == 0.0f || (d == 1.0f && i + 1 == e.length))) {
          return "a termination flag is not 0 or 1, or marks a record before the episode's last";
        }
        for (int k = 0; k < ActionDim; ++k) {
          const float m = mean_(k, r), s = std_(k, r);
          if (!(std::isnan(m) || std::isnan(s) || (std::isfinite(m) && std::isfinite(s) && s > 0))) {
            return "a stored expert is not finite or has a std that is not positive";
          }
        }
        if (std::isinf(value_(0, r))) return "a stored expert value is infinite";
      }
    }
    return nullptr;
  }

 private:
  template <typename Self, typename V>
  static void visit_state_of(Self& s, V& v) {
    v.tensor("buffer.obs", state::span(s.obs_), Check::any, Kind::bookkeeping);
    v.tensor("buffer.action", state::span(s.action_), Check::any, Kind::bookkeeping);
    v.tensor("buffer.expert_mean", state::span(s.mean_), Check::any, Kind::bookkeeping);
    v.tensor("buffer.expert_std", state::span(s.std_), Check::any, Kind::bookkeeping);
    v.tensor("buffer.reward", state::span(s.reward_), Check::any, Kind::bookkeeping);
    v.tensor("buffer.expert_value", state::span(s.value_), Check::any, Kind::bookkeeping);
    v.tensor("buffer.terminated", state::span(s.terminated_), Check::any, Kind::bookkeeping);
  }

  Index capacity_;
  Index head_ = 0;  // next ring position to write
  Index used_ = 0;  // records held by stored episodes
  std::uint64_t next_id_ = 0;
  std::deque<Span> episodes_;
  nn::Batch<float, ObsDim> obs_;
  nn::Batch<float, ActionDim> action_, mean_, std_;
  nn::Batch<float, 1> reward_, value_, terminated_;
};

}  // namespace bmpc
