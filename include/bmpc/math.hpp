#pragma once
/// \file
/// \brief Maths helpers: random numbers, two-hot regression, Gaussian policy maths and
/// the running scale.

#include "bmpc/math/gaussian.hpp"
#include "bmpc/math/random.hpp"
#include "bmpc/math/running_scale.hpp"
#include "bmpc/math/two_hot.hpp"
