#include <Eigen/Core>
#include <doctest/doctest.h>

#include <algorithm>
#include <cstdlib>
#include <span>
#include <vector>

#include "../support/gradcheck.hpp"

import sac.rl;

namespace critic_test {  // this file's names: tests/CMakeLists.txt compiles the suite's files in groups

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

namespace {
// backward_min_actions(g) against backward_actions with g on the smaller critic's columns and
// zeros on the other's, in float at the given sizes, on one thread and two.
template <int S, int A>
void check_min_actions(Eigen::Index batch, std::uint64_t seed) {
  using Twin = sac::rl::TwinCritic<S, A, Hidden<256, 256>, float>;
  sac::Rng rng(seed);
  Twin critic(rng, batch);
  Batch<S> s(S, batch);
  Batch<A> a(A, batch);
  Batch<1> g(1, batch);
  for (Eigen::Index i = 0; i < s.size(); ++i) s.data()[i] = rng.normal_float();
  for (Eigen::Index i = 0; i < a.size(); ++i) a.data()[i] = rng.normal_float();
  for (Eigen::Index i = 0; i < g.size(); ++i) g.data()[i] = rng.normal_float();
  critic.forward(s, a);
  Batch<1> g1 = Batch<1>::Zero(1, batch), g2 = Batch<1>::Zero(1, batch);
  Eigen::Index first = 0;
  for (Eigen::Index j = 0; j < batch; ++j) {
    const bool q1_smaller = critic.q1()(0, j) < critic.q2()(0, j);
    REQUIRE(critic.q1()(0, j) != critic.q2()(0, j));  // no tie among these
    (q1_smaller ? g1 : g2)(0, j) = g(0, j);
    first += q1_smaller ? 1 : 0;
  }
  INFO("S " << S << ", A " << A << ", batch " << batch << ", Q1 the smaller on " << first);
  REQUIRE(first > 0);
  REQUIRE(first < batch);  // both critics take part
  Batch<A> expected(A, batch);
  critic.backward_actions(g1, g2, expected);
  const auto bits = [](const Batch<A>& m) { return std::span<const float>(m.data(), std::size_t(m.size())); };
  for (int threads : {1, 2}) {
    sac::PairRunner runner(threads);
    Batch<A> got = Batch<A>::Constant(A, batch, 7.0f);
    critic.backward_min_actions(g, got, &runner);
    INFO("threads " << threads);
    if (sac::nn::small_gemm_available) {
      CHECK(sac::nn::bitwise_equal(bits(got), bits(expected)));
    } else {
      CHECK((got - expected).cwiseAbs().maxCoeff() <= 1e-5f * (1.0f + expected.cwiseAbs().maxCoeff()));
    }
  }
  const auto zero = [](float x) { return x == 0.0f; };
  CHECK(std::all_of(critic.q1_network().gradients().begin(), critic.q1_network().gradients().end(), zero));
  CHECK(std::all_of(critic.q2_network().gradients().begin(), critic.q2_network().gradients().end(), zero));
}
}  // namespace

TEST_CASE("dL/da through min(Q1, Q2) goes back through the smaller critic of each column only") {
  check_min_actions<3, 1>(256, 11);    // the tutorial's Pendulum critics
  check_min_actions<17, 6>(100, 12);   // HalfCheetah's, an uneven batch
}

TEST_CASE("dL/dmin(Q1, Q2)/da matches central differences; a tie splits it in halves; single-Q is Q1") {
  // Eigen's Random draws from std::rand: start it where a run of this test alone does, so that the
  // tests before it cannot move its inputs (with some draws no action reaches a live unit of this
  // small critic, and the central differences are all 0)
  std::srand(1);
  sac::Rng rng(13);
  Critic critic(rng, 5);
  Batch<3, double> s = Batch<3, double>::Random(3, 5);
  Batch<2, double> a = Batch<2, double>::Random(2, 5);
  const Batch<1, double> c = Batch<1, double>::Random(1, 5);
  auto loss = [&] {
    critic.forward(s, a);
    return (c.array() * critic.q1().array().min(critic.q2().array())).sum();
  };
  (void)loss();
  Batch<2, double> ga(2, 5);
  critic.backward_min_actions(c, ga);
  const std::vector<double> analytic(ga.data(), ga.data() + ga.size());
  const auto r = sac::test::check_gradient(std::span<double>(a.data(), 10), analytic, loss);
  CHECK(r.max_rel_error < 1e-6);
  CHECK(r.max_abs_numeric > 0.0);
  // equal critics: every column is a tie, and half of its gradient goes through each critic, as
  // torch.min's derivative sends it (halving is exact, so the sum is Q1's whole gradient exactly)
  std::copy(critic.q1_network().parameters().begin(), critic.q1_network().parameters().end(),
            critic.q2_network().parameters().begin());
  critic.forward(s, a);
  Batch<2, double> tie(2, 5), q1_only(2, 5);
  critic.backward_min_actions(c, tie);
  CHECK(critic.q1_network().input_gradient().cols() == 5);  // both critics took every column
  CHECK(critic.q2_network().input_gradient().cols() == 5);
  critic.backward_actions(c, Batch<1, double>::Zero(1, 5), q1_only);
  CHECK((tie - q1_only).norm() == 0.0);
  CHECK(tie.norm() > 0.0);
  // one tie among distinct values: that column gets half of each critic's gradient
  for (int h = 0; h < 7; ++h) critic.q2_network().parameters()[std::size_t(h) * 5 + 3] += 0.25;  // W1(h, 3): the first action's weights
  a(0, 2) = 0.0;  // so Q2 differs from Q1, except in value on a column whose first action is 0
  critic.forward(s, a);
  REQUIRE(critic.q1()(0, 2) == critic.q2()(0, 2));
  int differ = 0;
  for (int j = 0; j < 5; ++j) differ += critic.q1()(0, j) != critic.q2()(0, j) ? 1 : 0;
  REQUIRE(differ == 4);
  Batch<1, double> h1 = Batch<1, double>::Zero(1, 5), h2 = Batch<1, double>::Zero(1, 5);
  for (int j = 0; j < 5; ++j) {
    const double q1 = critic.q1()(0, j), q2 = critic.q2()(0, j);
    if (q1 <= q2) h1(0, j) = q1 == q2 ? c(0, j) / 2 : c(0, j);
    if (q2 <= q1) h2(0, j) = q1 == q2 ? c(0, j) / 2 : c(0, j);
  }
  Batch<2, double> mixed(2, 5), expected(2, 5);
  critic.backward_min_actions(c, mixed);
  critic.backward_actions(h1, h2, expected);
  CHECK((mixed - expected).norm() < 1e-14);
  critic.backward_actions(c, Batch<1, double>::Zero(1, 5), q1_only);
  CHECK((mixed.col(2) - q1_only.col(2)).norm() > 1e-6);  // the tied column is not Q1's alone (dQ2/da differs there)
  // single-Q: min over one critic is Q1
  sac::rl::TwinCritic<3, 2, Hidden<7, 5>, double> single(rng, 5, false);
  single.forward(s, a);
  Batch<2, double> one(2, 5), reference(2, 5);
  single.backward_min_actions(c, one);
  single.backward_actions(c, Batch<1, double>::Zero(1, 5), reference);
  CHECK((one - reference).norm() == 0.0);
  CHECK(one.norm() > 0.0);
}

}  // namespace critic_test
