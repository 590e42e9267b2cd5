#pragma once
/// \file
/// \brief Shapes shared by every layer: batches (features × samples) and the flat
/// parameter arena with its table of named tensors.

#include <Eigen/Core>
#include <string>

namespace bmpc::nn {

/// Signed index and size type of batches and arenas (Eigen::Index).
using Index = Eigen::Index;

/// A run-time-sized matrix. Layers compute on run-time-sized views of their fixed-size
/// shapes, so that every layer width shares one instantiation of Eigen's kernels: a
/// fixed-size expression is compiled anew for every width (most of a build's time), and
/// at these widths (tens to hundreds of rows) the run-time size costs nothing measurable
/// (docs/performance.md, "Build time").
template <typename S>
using DynamicMatrix = Eigen::Matrix<S, Eigen::Dynamic, Eigen::Dynamic>;
/// A run-time-sized column vector (see DynamicMatrix).
template <typename S>
using DynamicVector = Eigen::Matrix<S, Eigen::Dynamic, 1>;

/// A batch: `Rows` features × one column per sample (column-major, samples contiguous).
/// `Rows` documents the shape and sizes the batch where it is created; the type is
/// run-time sized (see DynamicMatrix), except for one-row batches, which stay row vectors.
template <typename S, int Rows>
using Batch = Eigen::Matrix<S, Rows == 1 ? 1 : Eigen::Dynamic, Eigen::Dynamic>;

/// A writable view of a batch (a whole Batch, a Map, or a block of one; no copy).
template <typename S, int Rows>
using BatchRef = Eigen::Ref<Batch<S, Rows>>;

/// A read-only view of a batch.
template <typename S, int Rows>
using ConstBatchRef = Eigen::Ref<const Batch<S, Rows>>;

/// A flat, heap-allocated block of scalars: the storage of a network's parameters,
/// gradients, optimiser moments and Polyak target, all in one layout.
template <typename S>
using Arena = Eigen::Matrix<S, Eigen::Dynamic, 1>;

/// One parameter tensor inside an arena, stored column-major as rows × cols.
/// A Linear weight is out × in, so its shape reads as PyTorch's `[out, in]`.
struct TensorInfo {
  std::string name;  ///< e.g. "layer0.linear.weight"
  Index offset;      ///< first scalar inside the arena
  Index rows;        ///< rows (out features for a Linear weight)
  Index cols;        ///< columns (in features for a Linear weight, 1 for a vector)
  Index size() const { return rows * cols; }  ///< number of scalars, rows · cols
};

}  // namespace bmpc::nn
