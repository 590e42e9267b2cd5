#pragma once
/// \file
/// \brief The learner and its terms: the value target, the model loss, the imitation and
/// max-Q objectives, the shards of an update, and the learner's configuration.

#include "bmpc/learn/config.hpp"
#include "bmpc/learn/imitation.hpp"
#include "bmpc/learn/learner.hpp"
#include "bmpc/learn/max_q.hpp"
#include "bmpc/learn/model_arena.hpp"
#include "bmpc/learn/model_loss.hpp"
#include "bmpc/learn/policy_sample.hpp"
#include "bmpc/learn/shards.hpp"
#include "bmpc/learn/td_target.hpp"
