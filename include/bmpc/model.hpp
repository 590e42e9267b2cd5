#pragma once
/// \file
/// \brief The world model: sizes, configuration, networks and the BMPC update.

#include "bmpc/model/config.hpp"
#include "bmpc/model/dims.hpp"
#include "bmpc/model/networks.hpp"
#include "bmpc/model/world_model.hpp"
