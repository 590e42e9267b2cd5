// The environment concept, the wrappers and the point-mass toy environment.

#include <catch2/catch.hpp>

#include <algorithm>
#include <chrono>
#include <vector>

#include "bmpc/env.hpp"

using namespace bmpc;

namespace {
// Reward 1 per step; terminates after `end` steps.
struct Counter {
  static constexpr int obs_dim = 1;
  static constexpr int action_dim = 1;
  int steps = 0, end = 1000;
  Observation<1> reset(std::uint64_t) {
    steps = 0;
    return Observation<1>::Zero();
  }
  StepResult<1> step(const ActionVector<1>&) {
    ++steps;
    StepResult<1> r;
    r.observation << static_cast<float>(steps);
    r.reward = 1.0;
    r.terminated = steps >= end;
    return r;
  }
};
struct NoStep {
  static constexpr int obs_dim = 1;
  static constexpr int action_dim = 1;
  Observation<1> reset(std::uint64_t);
};
}  // namespace

static_assert(Environment<Counter>);
static_assert(Environment<PointMass>);
static_assert(Environment<ActionRepeat<PointMass>>);
static_assert(Environment<TimeLimit<ActionRepeat<Counter>>>);
static_assert(Environment<RealTime<ActionRepeat<Counter>>>);
static_assert(!Environment<int>);
static_assert(!Environment<NoStep>);
static_assert(Resettable<NoStep> && !Steppable<NoStep>);

TEST_CASE("action repeat sums rewards and stops when the episode ends", "[env]") {
  ActionRepeat<Counter> env(Counter{}, 2);
  env.reset(0);
  auto r = env.step(ActionVector<1>::Zero());
  CHECK(r.reward == 2.0);
  CHECK(r.observation(0) == 2.0f);
  env.inner().end = 3;
  r = env.step(ActionVector<1>::Zero());  // inner steps 3 (terminal): stops there
  CHECK(r.reward == 1.0);
  CHECK(r.terminated);
  CHECK_THROWS_AS(ActionRepeat<Counter>(Counter{}, 0), ConfigError);
}

TEST_CASE("real time: a period per tick, the held action when the new one is late, counted, the loop's periods kept", "[env]") {
  using namespace std::chrono;
  struct Recorder : Counter {
    std::vector<float> applied;
    StepResult<1> step(const ActionVector<1>& a) {
      applied.push_back(a(0));
      return Counter::step(a);
    }
  };
  RealTime<Recorder> env(Recorder{}, milliseconds(10));
  RealTime<Recorder>::Clock::time_point t{};  // simulated time: the actor's computing advances it
  env.set_clock([&] { return t; }, [&](RealTime<Recorder>::Clock::time_point until) { t = std::max(t, until); });
  env.reset(0);
  const auto at = [](float x) { return ActionVector<1>::Constant(x); };
  t += milliseconds(3);  // on time: applied for the first period, returned at its end
  auto r = env.step(at(1));
  CHECK(t == RealTime<Recorder>::Clock::time_point(milliseconds(10)));
  CHECK(r.reward == 1.0);
  t += milliseconds(25);  // late by two periods: they ran on the held action
  r = env.step(at(2));
  CHECK(env.inner().applied == std::vector<float>{1, 1, 1, 2});
  CHECK(r.reward == 3.0);  // the rewards of every period since the last step
  CHECK(r.observation(0) == 4.0f);
  CHECK(env.late_actions() == 2);
  CHECK(t == RealTime<Recorder>::Clock::time_point(milliseconds(40)));
  // An episode that ends while the actor is late returns there.
  env.inner().end = 5;
  t += milliseconds(15);
  r = env.step(at(3));
  CHECK(r.terminated);
  CHECK(env.inner().applied.back() == 2.0f);
  CHECK(env.late_actions() == 3);
  // The control loop's periods: the actions arrived at 3, 35 and 55 ms.
  CHECK(env.loop_periods().count() == 2);
  CHECK(env.loop_periods().min() == Approx(0.020));
  CHECK(env.loop_periods().max() == Approx(0.032));
  env.reset(1);  // a new episode's first action starts no period
  env.step(at(0));
  CHECK(env.loop_periods().count() == 2);
  // Unpaced (period 0): the inner environment as it is.
  RealTime<Counter> unpaced(Counter{}, nanoseconds(0));
  unpaced.reset(0);
  CHECK(unpaced.step(at(0)).reward == 1.0);
  CHECK_THROWS_AS(RealTime<Counter>(Counter{}, milliseconds(-1)), ConfigError);
}

TEST_CASE("the time limit truncates after max_steps", "[env]") {
  TimeLimit<Counter> env(Counter{}, 3);
  env.reset(0);
  CHECK_FALSE(env.step(ActionVector<1>::Zero()).truncated);
  CHECK_FALSE(env.step(ActionVector<1>::Zero()).truncated);
  const auto r = env.step(ActionVector<1>::Zero());
  CHECK(r.truncated);
  CHECK_FALSE(r.terminated);
  env.reset(0);
  CHECK(env.steps() == 0);
}

TEST_CASE("point mass: seeded resets, rewards in (0, 1], the PD controller does well", "[env]") {
  PointMass a, b;
  CHECK(a.reset(5) == b.reset(5));
  CHECK(a.reset(5) != a.reset(6));
  Rng rng(1);
  double pd = 0, random = 0;
  const int episodes = 20;
  for (int e = 0; e < episodes; ++e) {
    a.reset(100 + e);
    b.reset(100 + e);
    for (int t = 0; t < 50; ++t) {
      const auto r = a.step(a.pd_action());
      ActionVector<2> u;
      u << static_cast<float>(2 * rng.uniform() - 1), static_cast<float>(2 * rng.uniform() - 1);
      const auto s = b.step(u);
      REQUIRE(r.reward > 0.0);
      REQUIRE(r.reward <= 1.0);
      pd += r.reward;
      random += s.reward;
      CHECK(r.truncated == (t == 49));
    }
  }
  pd /= episodes;
  random /= episodes;
  INFO("PD return " << pd << ", random return " << random);
  CHECK(pd > 40.0);
  CHECK(random < 20.0);
}
