// SimNorm over groups of 8 needs a width that is a multiple of 8.
#include "bmpc/nn.hpp"

using namespace bmpc::nn;
#ifdef BMPC_COMPILE_FAIL
using Layer = NormedLinear<4, 12, SimNorm<8>>;
#else
using Layer = NormedLinear<4, 16, SimNorm<8>>;
#endif

int main() {
  Layer layer;
  return Layer::param_count > 0 ? 0 : 1;
}
