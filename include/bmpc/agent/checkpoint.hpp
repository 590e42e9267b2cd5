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

/// Loads a checkpoint into the agent and returns the run position. Throws
/// CheckpointError (naming the file and the reason) for a missing, truncated, corrupt
/// or mismatched file, in which case the agent is left exactly as it was. A replay
/// buffer of another capacity (a run of another length) is moved into this agent's,
/// oldest episodes first.
template <typename Env, Dims D>
RunState load_checkpoint(Agent<Env, D>& agent, const std::filesystem::path& path) {
  using Model = typename Agent<Env, D>::Model;
  const io::CheckpointReader r(path, io::CheckpointHeader::of(D, sizeof(float)));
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
  if (!std::isfinite(scale) || !(scale > 0)) r.fail("the running scale is not a positive number");
  if (!model_params.allFinite() || !policy_params.allFinite() || !target.allFinite()) {
    r.fail("the parameters hold non-finite values");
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
    if (book[0] < agent.config().model.horizon + 1) r.fail("its replay buffer capacity is invalid");
    buffer_state.head = book[1];
    buffer_state.used = book[2];
    buffer_state.next_id = static_cast<std::uint64_t>(book[3]);
    nn::Index total = 0;
    for (std::size_t i = 4; i < book_size; i += 3) {
      const nn::Index start = book[i], length = book[i + 1];
      if (start < 0 || start >= book[0] || length < 1 || length > book[0]) {
        r.fail("the replay buffer's episode table is inconsistent");
      }
      total += length;
      buffer_state.episodes.push_back({start, length, static_cast<std::uint64_t>(book[i + 2])});
    }
    if (total != buffer_state.used || total > book[0] || buffer_state.head < 0 || buffer_state.head >= book[0]) {
      r.fail("the replay buffer's episode table is inconsistent");
    }
    // The stored ring, at its own capacity; moved into the agent's below.
    stored.emplace(book[0]);
    stored->for_each_block([&](const char* name, float* data, nn::Index n) {
      const auto bytes = r.section(std::string("buffer.") + name, static_cast<std::size_t>(n) * sizeof(float));
      std::memcpy(data, bytes.data(), bytes.size());
    });
    stored->set_state(buffer_state);
    if (stored->capacity() != buffer.capacity()) {
      // Another run length: refill a ring of this agent's capacity, oldest episodes first
      // (evicted as usual when it is smaller).
      typename Agent<Env, D>::Buffer resized(buffer.capacity());
      for (const auto& span : stored->episodes()) resized.add(stored->episode(span));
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
  if (stored) buffer = std::move(*stored);
  return RunState{runs[0], runs[1], runs[2], runs[3]};
}

}  // namespace bmpc
