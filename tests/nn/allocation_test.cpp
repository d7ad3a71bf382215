#include <Eigen/Core>
#include <doctest/doctest.h>

#include "../support/allocation_counter.hpp"

import sac.nn;

TEST_CASE("the counter sees allocations (so a zero below means something)") {
  sac::test::AllocationScope scope;
  sac::AlignedBuffer<float> buffer(100);
  CHECK(scope.count() >= 1);
  if (sac::test::counts_malloc()) {
    sac::test::AllocationScope eigen_scope;
    Eigen::MatrixXf m(300, 300);  // Eigen allocates through malloc
    m.setZero();
    // The block escapes through a volatile store: without it clang removed the pair of malloc and
    // free in a build without AVX, where malloc's 16-byte alignment is Eigen's and it calls malloc as it is.
    float* volatile escaped = m.data();
    (void)escaped;
    CHECK(eigen_scope.count() >= 1);
  }
}

TEST_CASE("Mlp forward and backward allocate nothing after construction") {
  sac::Rng rng(1);
  sac::nn::Mlp<3, 2, sac::nn::Hidden<256, 256>> net(rng, 256);
  sac::nn::Batch<3> x = sac::nn::Batch<3>::Random(3, 256);
  sac::nn::Batch<2> dy = sac::nn::Batch<2>::Random(2, 256);
  sac::nn::Batch<3> x1 = sac::nn::Batch<3>::Random(3, 1);
  sac::nn::Adam<float> adam(net.parameter_count, {});
  sac::test::AllocationScope scope;
  for (int i = 0; i < 3; ++i) {
    (void)net.forward(x);
    net.backward(dy);
    (void)net.backward_with_input(dy);
    (void)net.backward_input(dy);
    adam.step(net.parameters(), net.gradients());
    (void)net.forward(x1);
  }
  CHECK(scope.count() == 0);
}
