#pragma once
/// \file
/// \brief Deployment without the trainer: the network policy alone (`Policy`) and
/// exported models for a planner (`export_policy`, `load_model`).

#include "bmpc/deploy/model_file.hpp"
#include "bmpc/deploy/policy.hpp"
