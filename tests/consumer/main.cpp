// Uses the installed modules as a user's project would, with Eigen included beside them: a small
// network (orthogonally initialised, as PPO's are), one forward and backward, one Adam step, and
// Eigen arithmetic of the user's own, a QR among it. check.cmake builds it at -O3 and at -O0: both
// once failed to link `scalar * matrix` when a module's global module fragment held Eigen's QR
// headers.
#include <Eigen/Dense>
#include <cmath>
#include <cstdio>

import sac.nn;

int main() {
  sac::Rng rng(1);
  sac::nn::Mlp<3, 1, sac::nn::Hidden<16, 16>> net(rng, 4);
  sac::nn::orthogonal_initialize(net, rng, std::sqrt(2.0), 1.0);
  sac::nn::Batch<3> x = sac::nn::Batch<3>::Ones(3, 4);
  const float before = net.forward(x)(0, 0);
  sac::nn::Batch<1> dy = sac::nn::Batch<1>::Ones(1, 4);
  net.backward(dy);
  sac::nn::Adam<float> adam(net.parameter_count, {.lr = 1e-2});
  adam.step(net.parameters(), net.gradients());
  const float after = net.forward(x)(0, 0);
  // The user's own Eigen, row-major and column-major, scalar on the left.
  using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  const RowMajor r = 2.0 * RowMajor::Identity(2, 2);
  const Eigen::MatrixXd c = 3.0 * Eigen::MatrixXd::Identity(2, 2);
  const Eigen::HouseholderQR<Eigen::MatrixXd> qr(c);
  const Eigen::VectorXd solved = qr.solve(Eigen::VectorXd::Constant(2, 6.0));  // (2, 2)
  std::printf("consumer: output %.6f -> %.6f after one Adam step\n", double(before), double(after));
  const bool eigen_ok = r(1, 1) == 2.0 && c(1, 1) == 3.0 && std::abs(solved(1) - 2.0) < 1e-12;
  return after < before && eigen_ok ? 0 : 1;  // the step descends dL/dy = 1
}
