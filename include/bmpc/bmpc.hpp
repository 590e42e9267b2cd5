#pragma once
/// \file
/// \brief The whole public API of bmpc.

#include "bmpc/error.hpp"
#include "bmpc/math.hpp"
#include "bmpc/model.hpp"
#include "bmpc/nn.hpp"
#include "bmpc/version.hpp"
