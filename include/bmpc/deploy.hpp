#pragma once
/// \file
/// \brief Deployment without the trainer or the learner: the network policy alone
/// (`Policy`), and a planner (`Mppi` on a `ThreadPool`) over an exported model
/// (`load_model`).

#include "bmpc/deploy/config.hpp"
#include "bmpc/deploy/model_file.hpp"
#include "bmpc/deploy/policy.hpp"
#include "bmpc/distributed/thread_pool.hpp"
#include "bmpc/planning/mppi.hpp"
