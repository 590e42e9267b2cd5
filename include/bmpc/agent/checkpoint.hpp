#pragma once
/// \file
/// \brief Saving and loading a whole Agent (docs/checkpoints.md): every network, the
/// target, the optimiser states, the running scale, every generator, the counters, the
/// trainer's position and optionally the replay buffer.

#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "bmpc/agent/agent.hpp"
#include "bmpc/io/checkpoint.hpp"

namespace bmpc {

/// Where a training run stands (kept in checkpoints so that a run can resume).
struct RunState {
  std::int64_t step = 0;         ///< environment steps done
  std::int64_t episode = 0;      ///< training episodes done
  std::int64_t evaluations = 0;  ///< evaluations done
  std::int64_t next_eval = 0;    ///< step of the next evaluation
  std::int64_t dropped_episodes = 0;  ///< episodes dropped for a non-finite observation or reward
  std::int64_t dropped_in_a_row = 0;  ///< of those, the latest ones in a row
};

namespace detail {
template <typename S>
void put_arena(io::CheckpointWriter& w, const std::string& name, const nn::Arena<S>& a) {
  w.add_values(name, a.data(), static_cast<std::size_t>(a.size()));
}
inline void put_rng(io::CheckpointWriter& w, const std::string& name, const Rng& rng) {
  w.add_values(name, rng.state().data(), 4);
}
}  // namespace detail

/// Saves the agent (and the run position) atomically: a crash during the save leaves
/// the previous file intact. `with_buffer` adds the replay buffer (needed to resume).
template <typename Env, Dims D>
void save_checkpoint(Agent<Env, D>& agent, const std::filesystem::path& path, const RunState& run = {},
                     bool with_buffer = true) {
  if (!agent.weights_finite()) {
    throw NumericError("save_checkpoint: the weights are not finite; " + path.string() + " is left as it was");
  }
  auto& m = agent.model();
  io::CheckpointWriter w(io::CheckpointHeader::of(D, sizeof(float)));
  detail::put_arena(w, "model.params", m.model_params());
  detail::put_arena(w, "policy.params", m.policy_params());
  detail::put_arena(w, "target.params", m.target_value_params());
  for (auto [name, state] : {std::pair{"encoder", &m.encoder_adam()}, std::pair{"rest", &m.rest_adam()},
                             std::pair{"policy", &m.policy_adam()}}) {
    detail::put_arena(w, std::string("adam.") + name + ".m", state->exp_avg);
    detail::put_arena(w, std::string("adam.") + name + ".v", state->exp_avg_sq);
    const std::int64_t step = state->step;
    w.add_values(std::string("adam.") + name + ".step", &step, 1);
  }
  const float scale = m.scale().value();
  w.add_values("scale", &scale, 1);
  detail::put_rng(w, "rng.agent", agent.rng());
  detail::put_rng(w, "rng.model", m.rng());
  const auto planner_states = agent.planner().rng_states();
  w.add_values("rng.planner", planner_states.data()->data(), planner_states.size() * 4);
  const auto& warm = agent.planner().warm_start();
  w.add_values("planner.warm_start", warm.data(), static_cast<std::size_t>(warm.size()));
  const std::int64_t has_warm = agent.planner().has_warm_start() ? 1 : 0;
  w.add_values("planner.has_warm_start", &has_warm, 1);
  const std::int64_t counters[] = {agent.updates(), agent.total_updates(), agent.reanalyses(),
                                   agent.skipped_updates()};
  w.add_values("counters", counters, 4);
  const std::int64_t runs[] = {run.step, run.episode, run.evaluations, run.next_eval};
  w.add_values("run", runs, 4);
  // Optional when loading (files written before it existed read as zero faults).
  const std::int64_t faults[] = {agent.restored_weights(), run.dropped_episodes, run.dropped_in_a_row};
  w.add_values("faults", faults, 3);
  if (with_buffer) {
    auto& buffer = agent.buffer();
    buffer.for_each_block([&](const char* name, float* data, nn::Index n) {
      w.add_values(std::string("buffer.") + name, data, static_cast<std::size_t>(n));
    });
    const auto state = buffer.state();
    std::vector<std::int64_t> book{buffer.capacity(), state.head, state.used, static_cast<std::int64_t>(state.next_id)};
    for (const auto& s : state.episodes) {
      book.push_back(s.start);
      book.push_back(s.length);
      book.push_back(static_cast<std::int64_t>(s.id));
    }
    w.add_values("buffer.state", book.data(), book.size());
  }
  w.save(path);
}

/// Loads a checkpoint already read and validated by `r` (e.g. from memory); see the
/// overload that takes a path.
template <typename Env, Dims D>
RunState load_checkpoint(Agent<Env, D>& agent, const io::CheckpointReader& r) {
  using Model = typename Agent<Env, D>::Model;
  if (r.header().scalar_bytes != sizeof(float) || r.header().dims != io::CheckpointHeader::of(D, sizeof(float)).dims) {
    r.fail("it holds an agent of " + r.header().describe() + ", expected " +
           io::CheckpointHeader::of(D, sizeof(float)).describe());
  }
  auto& m = agent.model();
  // Read everything into temporaries first: nothing changes unless all of it is valid.
  auto arena = [&](const std::string& name, nn::Index size) {
    nn::Arena<float> a(size);
    r.read_values(name, a.data(), static_cast<std::size_t>(size));
    return a;
  };
  const auto model_params = arena("model.params", Model::model_param_count);
  const auto policy_params = arena("policy.params", Model::policy_param_count);
  const auto target = arena("target.params", m.target_value_params().size());
  struct AdamLoad {
    nn::Arena<float> m, v;
    std::int64_t step;
  };
  std::vector<AdamLoad> adam;
  for (auto [name, size] : {std::pair{"encoder", m.encoder_adam().size()}, std::pair{"rest", m.rest_adam().size()},
                            std::pair{"policy", m.policy_adam().size()}}) {
    AdamLoad a{arena(std::string("adam.") + name + ".m", size), arena(std::string("adam.") + name + ".v", size), 0};
    r.read_values(std::string("adam.") + name + ".step", &a.step, 1);
    adam.push_back(std::move(a));
  }
  float scale = 0;
  r.read_values("scale", &scale, 1);
  Rng::State agent_rng{}, model_rng{};
  r.read_values("rng.agent", agent_rng.data(), 4);
  r.read_values("rng.model", model_rng.data(), 4);
  std::vector<Rng::State> planner_rng(r.size_of("rng.planner") / sizeof(Rng::State));
  if (planner_rng.empty()) r.fail("section 'rng.planner' is missing");
  r.read_values("rng.planner", planner_rng.data()->data(), planner_rng.size() * 4);
  nn::Batch<float, D.action> warm = agent.planner().warm_start();
  r.read_values("planner.warm_start", warm.data(), static_cast<std::size_t>(warm.size()));
  std::int64_t has_warm = 0;
  r.read_values("planner.has_warm_start", &has_warm, 1);
  std::int64_t counters[4], runs[4];
  r.read_values("counters", counters, 4);
  r.read_values("run", runs, 4);
  std::int64_t faults[3] = {0, 0, 0};  // absent from older files, which also lack the third
  if (r.has("faults")) r.read_values("faults", faults, r.size_of("faults") == 16 ? 2 : 3);
  if (!std::isfinite(scale) || !(scale > 0)) r.fail("the running scale is not a positive number");
  if (!model_params.allFinite() || !policy_params.allFinite() || !target.allFinite()) {
    r.fail("the parameters hold non-finite values");
  }
  // Counts beyond 2^53 cannot come from a run (and would overflow as it goes on).
  constexpr std::int64_t max_count = std::int64_t{1} << 53;
  auto count_ok = [](std::int64_t v) { return v >= 0 && v <= max_count; };
  for (const AdamLoad& a : adam) {
    if (!a.m.allFinite() || !a.v.allFinite() || (a.v.array() < 0).any() || !count_ok(a.step)) {
      r.fail("an optimiser state is invalid (non-finite or negative moments, or a step out of range)");
    }
  }
  auto zero = [](const Rng::State& s) { return s[0] == 0 && s[1] == 0 && s[2] == 0 && s[3] == 0; };
  bool dead_rng = zero(agent_rng) || zero(model_rng);
  for (const auto& s : planner_rng) dead_rng = dead_rng || zero(s);
  if (dead_rng) r.fail("a random generator state is all zero");
  if (has_warm != 0 && !warm.allFinite()) r.fail("the planner's warm start is not finite");
  for (std::int64_t v : counters) {
    if (!count_ok(v)) r.fail("a counter is negative or out of range");
  }
  for (std::int64_t v : runs) {
    if (!count_ok(v)) r.fail("the run position is negative or out of range");
  }
  for (std::int64_t v : faults) {
    if (!count_ok(v)) r.fail("a fault counter is negative or out of range");
  }

  auto& buffer = agent.buffer();
  const bool with_buffer = r.has("buffer.state");
  typename Agent<Env, D>::Buffer::State buffer_state;
  std::optional<typename Agent<Env, D>::Buffer> stored;
  if (with_buffer) {
    const std::size_t book_size = r.size_of("buffer.state") / sizeof(std::int64_t);
    if (book_size < 4 || (book_size - 4) % 3 != 0) r.fail("malformed section 'buffer.state'");
    std::vector<std::int64_t> book(book_size);
    r.read_values("buffer.state", book.data(), book_size);
    // The capacity must match every record section before the ring is allocated (the
    // reward section bounds it by the file's size).
    const std::int64_t capacity = book[0];
    const std::size_t records = r.size_of("buffer.reward") / sizeof(float);
    if (capacity < agent.config().model.horizon + 1 || static_cast<std::size_t>(capacity) != records) {
      r.fail("its replay buffer capacity is invalid");
    }
    const std::pair<const char*, std::size_t> rows[] = {{"obs", D.obs}, {"action", D.action},
        {"expert_mean", D.action}, {"expert_std", D.action}, {"reward", 1}, {"expert_value", 1}};
    for (const auto& [name, n] : rows) {
      if (r.size_of(std::string("buffer.") + name) != records * n * sizeof(float)) {
        r.fail(std::string("section 'buffer.") + name + "' does not hold the replay buffer's capacity");
      }
    }
    buffer_state.head = book[1];
    buffer_state.used = book[2];
    buffer_state.next_id = static_cast<std::uint64_t>(book[3]);
    for (std::size_t i = 4; i < book_size; i += 3) {
      buffer_state.episodes.push_back({book[i], book[i + 1], static_cast<std::uint64_t>(book[i + 2])});
    }
    if (const char* why = Agent<Env, D>::Buffer::invalid_state(buffer_state, capacity)) {
      r.fail(std::string("the replay buffer's episode table is inconsistent: ") + why);
    }
    // The stored ring, at its own capacity; moved into the agent's below.
    stored.emplace(capacity);
    stored->for_each_block([&](const char* name, float* data, nn::Index n) {
      const auto bytes = r.section(std::string("buffer.") + name, static_cast<std::size_t>(n) * sizeof(float));
      std::memcpy(data, bytes.data(), bytes.size());
    });
    stored->set_state(buffer_state);
    if (const char* why = stored->invalid_records()) r.fail(std::string("its replay buffer is unusable: ") + why);
    if (stored->capacity() != buffer.capacity()) {
      // Another run length: refill a ring of this agent's capacity, oldest episodes first
      // (evicted as usual when it is smaller).
      typename Agent<Env, D>::Buffer resized(buffer.capacity());
      for (const auto& span : stored->episodes()) {
        if (span.length > resized.capacity()) {
          r.fail("a stored episode of " + std::to_string(span.length) + " records does not fit this agent's buffer of " +
                 std::to_string(resized.capacity()));
        }
        resized.add(stored->episode(span));
      }
      stored.emplace(std::move(resized));
    }
  }

  // Everything is valid: apply.
  m.model_params() = model_params;
  m.policy_params() = policy_params;
  m.target_value_params() = target;
  nn::AdamState<float>* states[] = {&m.encoder_adam(), &m.rest_adam(), &m.policy_adam()};
  for (int i = 0; i < 3; ++i) {
    states[i]->exp_avg = adam[static_cast<std::size_t>(i)].m;
    states[i]->exp_avg_sq = adam[static_cast<std::size_t>(i)].v;
    states[i]->step = adam[static_cast<std::size_t>(i)].step;
  }
  m.scale().set_value(scale);
  agent.rng().set_state(agent_rng);
  m.rng().set_state(model_rng);
  const auto current = agent.planner().rng_states();
  if (planner_rng.size() == current.size()) {
    agent.planner().set_rng_states(planner_rng);
  } else {
    // Another thread count: keep the planner's stream, derive the per-thread ones.
    std::vector<Rng::State> states(current.size());
    Rng base;
    base.set_state(planner_rng[0]);
    for (std::size_t k = 0; k < states.size(); ++k) {
      states[k] = base.state();
      base.jump();
    }
    agent.planner().set_rng_states(states);
  }
  agent.planner().reset();
  if (has_warm != 0) agent.planner().set_warm_start(warm);
  agent.set_counters(counters[0], counters[1], counters[2], counters[3]);
  agent.set_restored_weights(faults[0]);
  agent.keep_good_state();
  if (stored) buffer = std::move(*stored);
  return RunState{runs[0], runs[1], runs[2], runs[3], faults[1], faults[2]};
}

/// Loads a checkpoint into the agent and returns the run position. Throws
/// CheckpointError (naming the file and the reason) for a missing, truncated, corrupt
/// or mismatched file, in which case the agent is left exactly as it was. A replay
/// buffer of another capacity (a run of another length) is moved into this agent's,
/// oldest episodes first.
template <typename Env, Dims D>
RunState load_checkpoint(Agent<Env, D>& agent, const std::filesystem::path& path) {
  return load_checkpoint(agent, io::CheckpointReader(path, io::CheckpointHeader::of(D, sizeof(float))));
}

}  // namespace bmpc
