#pragma once
/// \file
/// \brief The agent, its configuration, checkpoints and the training loop.

#include "bmpc/agent/agent.hpp"
#include "bmpc/agent/checkpoint.hpp"
#include "bmpc/agent/config.hpp"
#include "bmpc/agent/trainer.hpp"
