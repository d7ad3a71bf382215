// Test support: a task's saved state must load back exactly, and a state whose step count is not
// a whole number within the time limit must be refused before anything changes.
#pragma once
#include <doctest/doctest.h>

#include <cstddef>
#include <initializer_list>
#include <vector>

import sac.core;

namespace sac::test {

/// Loads `state` (saved from another instance) into `env` and checks it reads back the same;
/// then steps `env` by `action` so that its state differs, and checks that each of `bad_counts`
/// put at `state[count_index]` is refused as corrupt_data with `env`'s state unchanged.
template <class Env, class Action>
void check_saved_state(Env& env, const std::vector<double>& state, std::size_t count_index, const Action& action,
                       std::initializer_list<double> bad_counts) {
  REQUIRE(env.load_state(state).has_value());
  CHECK(env.save_state() == state);
  (void)env.step(action);
  const std::vector<double> kept = env.save_state();
  REQUIRE(kept != state);
  for (double count : bad_counts) {
    CAPTURE(count);
    std::vector<double> bad = state;
    bad[count_index] = count;
    const auto r = env.load_state(bad);
    REQUIRE_FALSE(r.has_value());
    CHECK(r.error().code == sac::ErrorCode::corrupt_data);
    CHECK(env.save_state() == kept);
  }
}

}  // namespace sac::test
