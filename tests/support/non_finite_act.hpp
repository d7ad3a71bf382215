// Test support: an agent's act() given an observation with NaN or Inf returns NaN (never a finite
// action computed from a ReLU that read NaN as 0) and leaves the agent as it was: a twin agent
// that acted on a finite observation instead acts the same bits afterwards, deterministic and
// stochastic (the noise stream advances as for any observation).
#pragma once
#include <doctest/doctest.h>

#include <cmath>
#include <initializer_list>
#include <limits>

import sac.rl;

namespace sac::test {

/// `make()` twice gives twin agents; `good` is a finite observation. Each entry of `good` in turn
/// is replaced by each of `bad_values` (NaN, Inf and -Inf unless given).
template <class Make, class Observation>
void check_non_finite_act(Make&& make, const Observation& good,
                          std::initializer_list<float> bad_values = {std::numeric_limits<float>::quiet_NaN(),
                                                                     std::numeric_limits<float>::infinity(),
                                                                     -std::numeric_limits<float>::infinity()}) {
  using sac::rl::ActMode;
  for (const float bad_value : bad_values) {
    for (int at = 0; at < Observation::RowsAtCompileTime; ++at) {
      CAPTURE(bad_value);
      CAPTURE(at);
      auto agent = make(), twin = make();
      // The first act with these parameters and a later one take different paths (from the
      // second on, a hidden layer reads a copy of W that skips the columns zero inputs multiply).
      for (int k = 0; k < 2; ++k) {
        CHECK(agent.act(good, ActMode::deterministic) == twin.act(good, ActMode::deterministic));
        Observation bad = good;
        bad[at] = bad_value;
        for (const ActMode mode : {ActMode::deterministic, ActMode::stochastic}) {
          const auto a = agent.act(bad, mode);
          for (int j = 0; j < a.size(); ++j) CHECK(std::isnan(a[j]));
          (void)twin.act(good, mode);
        }
      }
      CHECK(agent.act(good, ActMode::deterministic) == twin.act(good, ActMode::deterministic));
      CHECK(agent.act(good, ActMode::stochastic) == twin.act(good, ActMode::stochastic));
    }
  }
}

}  // namespace sac::test
