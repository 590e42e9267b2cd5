// A hand-written planning model that lacks a member must be rejected with a sentence
// naming it; BMPC_MISSING picks which (see tests/CMakeLists.txt).
#include "bmpc/planning/mppi.hpp"

using namespace bmpc;

struct DoubleIntegrator {
  using Scalar = double;
  static constexpr int obs_dim = 2, action_dim = 1, latent_dim = 2;
  struct Workspace {};
  Workspace make_workspace(nn::Index) const { return {}; }
#if !defined(BMPC_COMPILE_FAIL) || BMPC_MISSING != 1
  double discount() const { return 0.99; }
#endif
  void encode(nn::ConstBatchRef<double, 2> obs, nn::BatchRef<double, 2> z, Workspace&) const { z = obs; }
#if !defined(BMPC_COMPILE_FAIL) || BMPC_MISSING != 2
  void next(nn::ConstBatchRef<double, 2> z, nn::ConstBatchRef<double, 1> a, nn::BatchRef<double, 2> out,
            Workspace&) const {
    out.row(0) = z.row(0) + 0.1 * z.row(1);
    out.row(1) = z.row(1) + 0.1 * a.row(0);
  }
#endif
  void reward(nn::ConstBatchRef<double, 2> z, nn::ConstBatchRef<double, 1>, nn::BatchRef<double, 1> r,
              Workspace&) const {
    r = -z.colwise().squaredNorm();
  }
#if !defined(BMPC_COMPILE_FAIL) || BMPC_MISSING != 3
  void value(nn::ConstBatchRef<double, 2>, nn::BatchRef<double, 1> v, Workspace&, Rng&) const { v.setZero(); }
#endif
};

int main() {
  DoubleIntegrator model;
  ThreadPool pool(1);
  Mppi<DoubleIntegrator> planner(model, MppiConfig{.num_pi_trajs = 0}, pool);
  return planner.iterations() > 0 ? 0 : 1;
}
