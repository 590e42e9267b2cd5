#pragma once
/// \file
/// \brief The environment concept, wrappers and the point-mass toy environment.

#include "bmpc/env/environment.hpp"
#include "bmpc/env/point_mass.hpp"
#include "bmpc/env/wrappers.hpp"
