#pragma once
/// \file
/// \brief The agent, its configuration, the free functions over it (evaluation,
/// checkpoints, training across processes), the episode loop and the training loop.

#include "bmpc/agent/actor.hpp"
#include "bmpc/agent/agent.hpp"
#include "bmpc/agent/checkpoint.hpp"
#include "bmpc/agent/config.hpp"
#include "bmpc/agent/distributed_run.hpp"
#include "bmpc/agent/evaluation.hpp"
#include "bmpc/agent/online_learner.hpp"
#include "bmpc/agent/progress.hpp"
#include "bmpc/agent/rollout.hpp"
#include "bmpc/agent/trainer.hpp"
