#pragma once
/// \file
/// \brief The whole public API of bmpc.

#include "bmpc/agent.hpp"
#include "bmpc/buffer/replay_buffer.hpp"
#include "bmpc/core/error.hpp"
#include "bmpc/deploy.hpp"
#include "bmpc/env.hpp"
#include "bmpc/io/checkpoint.hpp"
#include "bmpc/io/config_text.hpp"
#include "bmpc/io/state.hpp"
#include "bmpc/learn.hpp"
#include "bmpc/math.hpp"
#include "bmpc/model.hpp"
#include "bmpc/nn.hpp"
#include "bmpc/planning/mppi.hpp"
#include "bmpc/version.hpp"
