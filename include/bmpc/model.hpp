#pragma once
/// \file
/// \brief The world model: sizes, configuration, networks, the inference model, the
/// policy head, and the learner with its update.

#include "bmpc/core/dims.hpp"
#include "bmpc/model/config.hpp"
#include "bmpc/model/learner.hpp"
#include "bmpc/model/learner_config.hpp"
#include "bmpc/model/model.hpp"
#include "bmpc/model/networks.hpp"
#include "bmpc/model/policy_head.hpp"
#include "bmpc/model/training_batch.hpp"
