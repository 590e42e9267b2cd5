#pragma once
/// \file
/// \brief The fixed-size neural-network core: layers, MLPs, initialisation, optimisers.

#include "bmpc/nn/activation.hpp"
#include "bmpc/nn/gemm.hpp"
#include "bmpc/nn/init.hpp"
#include "bmpc/nn/layer_norm.hpp"
#include "bmpc/nn/linear.hpp"
#include "bmpc/nn/mlp.hpp"
#include "bmpc/nn/normed_linear.hpp"
#include "bmpc/nn/optim.hpp"
#include "bmpc/nn/tensor.hpp"
