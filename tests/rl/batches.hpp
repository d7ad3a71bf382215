// Test support: transition batches filled from a seeded generator, shared by the agents' tests.
#pragma once
#include <Eigen/Core>
#include <cstdint>

import sac.rl;

namespace sac::test {

/// A double batch for the gradient checks: normal states and next states, actions uniform in
/// [-0.9, 0.9] (inside tanh's range), normal rewards, done on every third sample.
template <int S, int A>
void fill_batch(sac::rl::TransitionBatch<S, A, double>& batch, std::uint64_t seed) {
  sac::Rng rng(seed);
  for (int i = 0; i < batch.size(); ++i) {
    for (int j = 0; j < S; ++j) {
      batch.states()(j, i) = rng.normal_double();
      batch.next_states()(j, i) = rng.normal_double();
    }
    for (int j = 0; j < A; ++j) batch.actions()(j, i) = rng.uniform(-0.9, 0.9);
    batch.rewards()(0, i) = rng.normal_double();
    batch.dones()(0, i) = i % 3 == 0 ? 1.0 : 0.0;
  }
}

/// A float batch from `data`: normal states, uniform actions in [-1, 1], normal rewards, and done
/// on every `done_every`-th sample (0: never).
template <int S, int A>
void fill_float_batch(sac::rl::TransitionBatch<S, A>& batch, sac::Rng& data, int done_every) {
  for (int i = 0; i < batch.size(); ++i) {
    for (int j = 0; j < S; ++j) {
      batch.states()(j, i) = data.normal_float();
      batch.next_states()(j, i) = data.normal_float();
    }
    for (int j = 0; j < A; ++j) batch.actions()(j, i) = data.uniform(-1.0f, 1.0f);
    batch.rewards()(0, i) = data.normal_float();
    batch.dones()(0, i) = done_every > 0 && i % done_every == 0 ? 1.0f : 0.0f;
  }
}

}  // namespace sac::test
