// An Mlp whose widths do not chain (8 into 7) must be rejected by Mlp's own check.
#include "bmpc/nn.hpp"

using namespace bmpc::nn;
#ifdef BMPC_COMPILE_FAIL
using Net = Mlp<float, NormedLinear<4, 8>, NormedLinear<7, 3>>;
#else
using Net = Mlp<float, NormedLinear<4, 8>, NormedLinear<8, 3>>;
#endif

int main() {
  Net net;
  return Net::param_count > 0 ? 0 : 1;
}
