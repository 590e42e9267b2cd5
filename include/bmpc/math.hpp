#pragma once
/// \file
/// \brief Maths helpers: random numbers, two-hot regression, Gaussian policy maths, the
/// running scale and summaries with confidence intervals.

#include "bmpc/math/gaussian.hpp"
#include "bmpc/math/random.hpp"
#include "bmpc/math/running_scale.hpp"
#include "bmpc/math/statistics.hpp"
#include "bmpc/math/two_hot.hpp"
