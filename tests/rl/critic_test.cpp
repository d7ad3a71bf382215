#include <Eigen/Core>
#include <doctest/doctest.h>

#include <vector>

#include "../support/gradcheck.hpp"

import sac.rl;

namespace {
using sac::nn::Batch;
using sac::nn::Hidden;
using Critic = sac::rl::TwinCritic<3, 2, Hidden<7, 5>, double>;
}  // namespace

TEST_CASE("Q1 and Q2 are different networks on concat(s, a)") {
  sac::Rng rng(1);
  Critic critic(rng, 4);
  Batch<3, double> s = Batch<3, double>::Random(3, 4);
  Batch<2, double> a = Batch<2, double>::Random(2, 4);
  critic.forward(s, a);
  CHECK((critic.q1() - critic.q2()).norm() > 0.0);
  Batch<5, double> x(5, 4);
  x << s, a;
  const Batch<1, double> direct = critic.q1_network().forward(x);
  critic.forward(s, a);
  CHECK((critic.q1() - direct).norm() == 0.0);
}

TEST_CASE("dQ/da through both critics matches central differences and touches no weight gradient") {
  sac::Rng rng(2);
  Critic critic(rng, 4);
  Batch<3, double> s = Batch<3, double>::Random(3, 4);
  Batch<2, double> a = Batch<2, double>::Random(2, 4);
  Batch<1, double> c1 = Batch<1, double>::Random(1, 4), c2 = Batch<1, double>::Random(1, 4);
  auto loss = [&] {
    critic.forward(s, a);
    return (c1.array() * critic.q1().array()).sum() + (c2.array() * critic.q2().array()).sum();
  };
  (void)loss();
  Batch<2, double> ga(2, 4);
  critic.backward_actions(c1, c2, ga);
  for (double g : critic.q1_network().gradients()) CHECK(g == 0.0);
  for (double g : critic.q2_network().gradients()) CHECK(g == 0.0);
  const std::vector<double> analytic(ga.data(), ga.data() + ga.size());
  const auto r = sac::test::check_gradient(std::span<double>(a.data(), 8), analytic, loss);
  CHECK(r.max_rel_error < 1e-6);
  CHECK(r.max_abs_numeric > 0.0);
}

TEST_CASE("Polyak on critics: tau = 1 copies, small tau moves by exactly tau; a target is a deep copy") {
  sac::Rng rng(3);
  Critic online(rng, 1);
  Critic target = online;  // deep copy
  CHECK(target.q1_network().parameters().data() != online.q1_network().parameters().data());
  online.q1_network().parameters()[0] += 1.0;
  CHECK(target.q1_network().parameters()[0] == online.q1_network().parameters()[0] - 1.0);
  const double before = target.q1_network().parameters()[0];
  const double on = online.q1_network().parameters()[0];
  sac::rl::polyak_update(target, online, 0.01);
  CHECK(target.q1_network().parameters()[0] == 0.01 * on + 0.99 * before);
  sac::rl::polyak_update(target, online, 1.0);
  CHECK(sac::nn::bitwise_equal(target.q1_network().parameters(), online.q1_network().parameters()));
  CHECK(sac::nn::bitwise_equal(target.q2_network().parameters(), online.q2_network().parameters()));
}

TEST_CASE("single-Q mode uses Q1 only") {
  sac::Rng rng(4);
  sac::rl::TwinCritic<3, 2, Hidden<7, 5>, double> single(rng, 2, false);
  CHECK_FALSE(single.twin());
  CHECK(single.parameter_count() == Critic::Network::parameter_count);
  Batch<3, double> s = Batch<3, double>::Random(3, 2);
  Batch<2, double> a = Batch<2, double>::Random(2, 2);
  single.forward(s, a);
  CHECK((single.q1() - single.q2()).norm() == 0.0);
}
