// OpenBLAS's cblas_sgemm for the kernel benchmark (blas_products.hpp).
#include "blas_products.hpp"

#if defined(BMPC_BENCH_OPENBLAS)
#include <cblas.h>

namespace bench {

namespace {
void openblas_multiply(int m, int n, int k, const float* w, const float* x, float* y) {
  cblas_sgemm(CblasColMajor, CblasNoTrans, CblasNoTrans, m, n, k, 1.0f, w, m, x, k, 0.0f, y, m);
}
}  // namespace

BlasProduct openblas_product() {
  openblas_set_num_threads(1);
  return {openblas_multiply, openblas_get_corename()};
}

}  // namespace bench
#else
namespace bench {
BlasProduct openblas_product() { return {}; }
}  // namespace bench
#endif
