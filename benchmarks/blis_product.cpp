// BLIS's bli_sgemm for the kernel benchmark (blas_products.hpp).
#include "blas_products.hpp"

#if defined(BMPC_BENCH_BLIS)
#include <blis.h>

namespace bench {

namespace {
void blis_multiply(int m, int n, int k, const float* w, const float* x, float* y) {
  float one = 1.0f, zero = 0.0f;
  bli_sgemm(BLIS_NO_TRANSPOSE, BLIS_NO_TRANSPOSE, m, n, k, &one, const_cast<float*>(w), 1, m,
            const_cast<float*>(x), 1, k, &zero, y, 1, m);
}
}  // namespace

BlasProduct blis_product() {
  bli_thread_set_num_threads(1);
  return {blis_multiply, bli_arch_string(bli_arch_query_id())};
}

}  // namespace bench
#else
namespace bench {
BlasProduct blis_product() { return {}; }
}  // namespace bench
#endif
