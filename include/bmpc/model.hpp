#pragma once
/// \file
/// \brief The world model: sizes, configuration, networks, the inference model and the
/// policy head (the learner that trains it: bmpc/learn.hpp).

#include "bmpc/core/dims.hpp"
#include "bmpc/model/config.hpp"
#include "bmpc/model/model.hpp"
#include "bmpc/model/networks.hpp"
#include "bmpc/model/policy_head.hpp"
#include "bmpc/model/training_batch.hpp"
