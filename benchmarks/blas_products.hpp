// Debian's BLIS and OpenBLAS single-precision GEMM, y = W x on one thread, for the
// kernel benchmark to measure beside nn::Gemm (docs/performance.md, "Kernels"). Each is
// compiled where CMake found the library (BMPC_BENCH_BLIS, BMPC_BENCH_OPENBLAS); the
// benchmark reports the others as skipped.
#pragma once

#include <string>

namespace bench {

// y (m × n) = W (m × k) x (k × n), all column-major and contiguous.
using ProductFn = void (*)(int m, int n, int k, const float* w, const float* x, float* y);

struct BlasProduct {
  ProductFn multiply = nullptr;  // nullptr: the build did not find the library
  std::string kernel;                // the kernel set the library chose for this CPU
};

BlasProduct blis_product();      // BLIS's typed API, bli_sgemm (the serial build)
BlasProduct openblas_product();  // OpenBLAS's cblas_sgemm, its threads set to one

}  // namespace bench
