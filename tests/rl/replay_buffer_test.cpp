#include <Eigen/Core>
#include <doctest/doctest.h>

#include <cstddef>
#include <limits>
#include <new>
#include <set>
#include <span>
#include <utility>

#include "../support/contract_throw.hpp"

import sac.rl;

namespace replay_buffer_test {  // this file's names: tests/CMakeLists.txt compiles the suite's files in groups

namespace {
using Buffer = sac::rl::ReplayBuffer<3, 1>;
void add_numbered(Buffer& b, int k) {
  const float f = float(k);
  b.add(sac::rl::Observation<3>(f, f + 0.1f, f + 0.2f), sac::rl::Action<1>(f / 100.0f), -f,
        sac::rl::Observation<3>(f + 1, f + 1.1f, f + 1.2f), k % 2 == 0);
}
}  // namespace

TEST_CASE("bytes per transition are what the fields need") {
  CHECK(Buffer::bytes_per_transition == 4 * (3 + 1 + 1 + 3) + 1);
  CHECK(Buffer(1000).reserved_bytes() == 1000 * 33);
}

TEST_CASE("a capacity whose arrays' sizes overflow a size_t throws std::bad_alloc before allocating") {
  // 2^62 + 5 transitions: the float arrays' byte counts wrap to a few dozen bytes (4 x 2^62 =
  // 2^64), refused by AlignedBuffer's check. (Before it, the 1-byte flags' allocation of 2^62 + 5
  // bytes was what failed; a float-only buffer of that count got 64 bytes.)
  CHECK_THROWS_AS(Buffer{(std::size_t{1} << 62) + 5}, std::bad_alloc);
  // 3 x (2^64 / 3 + 1) states wrap to 2, refused by element_count.
  CHECK_THROWS_AS(Buffer{std::numeric_limits<std::size_t>::max() / 3 + 1}, std::bad_alloc);
}

TEST_CASE("a copy is deep; a move takes the transitions and leaves an empty buffer that refuses add()") {
  sac::test::ThrowOnContract throwing;
  Buffer b(4);
  for (int k = 0; k < 3; ++k) add_numbered(b, k);
  Buffer copy = b;
  add_numbered(copy, 7);
  CHECK(b.size() == 3);
  CHECK(copy.size() == 4);
  CHECK(b.raw_rewards()[2] == -2.0f);
  Buffer moved = std::move(b);
  CHECK(moved.size() == 3);
  CHECK(moved.capacity() == 4);
  CHECK(moved.raw_rewards()[2] == -2.0f);
  // The moved-from buffer kept its counters before: its spans ran over storage it no longer had,
  // and add() wrote through a null pointer.
  CHECK(b.size() == 0);
  CHECK(b.capacity() == 0);
  CHECK(b.raw_states().empty());
  CHECK_THROWS_AS(add_numbered(b, 9), sac::test::ContractBroken);
  b = std::move(copy);  // a moved-from buffer takes storage again
  CHECK(b.size() == 4);
  CHECK(b.raw_rewards()[3] == -7.0f);
  add_numbered(b, 10);
  CHECK(b.raw_rewards()[0] == -10.0f);  // the ring's oldest slot
  CHECK(copy.capacity() == 0);
}

TEST_CASE("the ring overwrites the oldest transition when full") {
  Buffer b(4);
  for (int k = 0; k < 6; ++k) add_numbered(b, k);
  CHECK(b.size() == 4);
  CHECK(b.next_index() == 2);
  sac::rl::TransitionBatch<3, 1> batch(1);
  b.gather(0, batch, 0);  // slot 0 now holds transition 4
  CHECK(batch.states()(0, 0) == 4.0f);
  CHECK(batch.rewards()(0, 0) == -4.0f);
  CHECK(batch.next_states()(2, 0) == doctest::Approx(5.2f));
  CHECK(batch.dones()(0, 0) == 1.0f);
  b.gather(3, batch, 0);  // slot 3 still holds transition 3
  CHECK(batch.actions()(0, 0) == doctest::Approx(0.03f));
  CHECK(batch.dones()(0, 0) == 0.0f);
}

TEST_CASE("clear forgets every transition: the next add writes slot 0, and sampling sees only what follows") {
  sac::test::ThrowOnContract guard;
  Buffer b(4);
  for (int k = 0; k < 6; ++k) add_numbered(b, k);
  b.clear();
  CHECK(b.size() == 0);
  CHECK(b.next_index() == 0);
  CHECK(b.capacity() == 4);
  sac::rl::TransitionBatch<3, 1> batch(8);
  sac::Rng rng(3);
  CHECK_THROWS_AS(b.sample(rng, batch), sac::test::ContractBroken);  // empty again
  add_numbered(b, 7);
  CHECK(b.size() == 1);
  CHECK(b.next_index() == 1);
  b.sample(rng, batch);
  for (int i = 0; i < 8; ++i) CHECK(batch.states()(0, i) == 7.0f);
}

TEST_CASE("sampling is uniform over what is stored, reproducible from the seed") {
  Buffer b(100);
  for (int k = 0; k < 10; ++k) add_numbered(b, k);
  sac::rl::TransitionBatch<3, 1> batch(2000);
  sac::Rng rng(5);
  b.sample(rng, batch);
  std::set<int> seen;
  int counts[10] = {};
  for (int i = 0; i < 2000; ++i) {
    const int k = int(batch.states()(0, i));
    REQUIRE(k >= 0);
    REQUIRE(k < 10);
    ++counts[k];
    CHECK(batch.rewards()(0, i) == -float(k));  // a column is one whole transition
  }
  for (int c : counts) CHECK(c > 120);  // expected 200 each
  sac::rl::TransitionBatch<3, 1> again(2000);
  sac::Rng rng2(5);
  b.sample(rng2, again);
  CHECK(sac::nn::bitwise_equal(std::span<const float>(batch.states().data(), 6000),
                               std::span<const float>(again.states().data(), 6000)));
}

TEST_CASE("column i of a sample is the i-th index drawn, for batches shorter and longer than the draws kept ahead") {
  Buffer b(1000);
  for (int k = 0; k < 1000; ++k) add_numbered(b, k);
  for (sac::nn::Index n : {1, 7, 8, 9, 17, 256}) {
    sac::rl::TransitionBatch<3, 1> batch(n);
    sac::Rng rng(9), replay(9);
    b.sample(rng, batch);
    bool in_order = true;
    for (sac::nn::Index i = 0; i < n; ++i) {
      const float k = float(replay.below(1000));  // what one draw per column, copied at once, gives
      in_order = in_order && batch.states()(0, i) == k && batch.rewards()(0, i) == -k && batch.dones()(0, i) == (int(k) % 2 == 0 ? 1.0f : 0.0f);
    }
    CAPTURE(n);
    CHECK(in_order);
    CHECK(rng == replay);  // no draw more or less
  }
}

TEST_CASE("sampling an empty buffer is a contract violation") {
  sac::test::ThrowOnContract guard;
  Buffer b(4);
  sac::rl::TransitionBatch<3, 1> batch(1);
  sac::Rng rng(0);
  CHECK_THROWS_AS(b.sample(rng, batch), sac::test::ContractBroken);
}

}  // namespace replay_buffer_test
