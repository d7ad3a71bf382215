#include <doctest/doctest.h>
#include <sched.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <thread>
#include <vector>

#include "../support/contract_throw.hpp"

import sac.core;

namespace {
// Busy work of about `iterations` dependent multiply-adds, kept from being optimised away through `sink`.
void busy(std::uint64_t iterations, volatile double& sink) {
  double x = 1.0;
  for (std::uint64_t k = 0; k < iterations; ++k) x = x * 1.0000001 + 1e-9;
  sink = sink + x;
}
}  // namespace

TEST_CASE("one thread runs both tasks on the caller, first then second") {
  sac::PairRunner runner(1);
  CHECK(runner.threads() == 1);
  std::vector<int> order;
  runner.run([&] { order.push_back(1); }, [&] { order.push_back(2); });
  CHECK(order == std::vector<int>{1, 2});
}

// The first task waits (up to 10 s) for the second to be done: the helper takes it, on another
// thread, while the first runs. (Were the helper never to take a task, the caller would run the
// second itself once the wait is over, and the ids would be equal.)
TEST_CASE("two threads: the second task runs on another thread, and run() returns after both") {
  sac::PairRunner runner(2);
  CHECK(runner.threads() == 2);
  std::thread::id first, second;
  std::atomic<bool> second_done{false};
  int a = 0, b = 0;
  runner.run(
      [&] {
        first = std::this_thread::get_id();
        const auto start = std::chrono::steady_clock::now();
        while (!second_done.load() && std::chrono::steady_clock::now() - start < std::chrono::seconds(10)) {
        }
        a = 1;
      },
      [&] {
        second = std::this_thread::get_id();
        b = 2;
        second_done.store(true);
      });
  CHECK(first == std::this_thread::get_id());
  CHECK(second != first);
  CHECK(a + b == 3);
}

// This thread is pinned to one CPU before the runner starts its helper, which inherits the mask:
// while this thread runs its task the helper cannot, so run() often finds the second task not
// taken and runs it here. Every second task must run exactly once, on one thread or the other,
// and be done when run() returns.
TEST_CASE("a second task the helper has not taken runs on the caller, exactly once") {
  cpu_set_t before;
  REQUIRE(sched_getaffinity(0, sizeof before, &before) == 0);
  int cpu = 0;
  while (!CPU_ISSET(cpu, &before)) ++cpu;
  cpu_set_t one;
  CPU_ZERO(&one);
  CPU_SET(cpu, &one);
  REQUIRE(sched_setaffinity(0, sizeof one, &one) == 0);
  {
    sac::PairRunner runner(2);
    const std::thread::id caller = std::this_thread::get_id();
    volatile double sink_first = 0, sink_second = 0;
    int on_caller = 0, on_helper = 0;
    std::uint64_t sum = 0;
    constexpr int n = 2000;
    for (int i = 0; i < n; ++i) {
      runner.run([&] { busy(2000, sink_first); },
                 [&] {  // long enough that the caller is often preempted while it runs this (a second run would show)
                   busy(2000, sink_second);
                   (std::this_thread::get_id() == caller ? on_caller : on_helper) += 1;
                   sum += std::uint64_t(i);
                 });
      CHECK(on_caller + on_helper == i + 1);
    }
    CHECK(sum == std::uint64_t(n) * (n - 1) / 2);
    CHECK(on_caller > 0);
    MESSAGE("second tasks run on the caller: " << on_caller << ", on the helper: " << on_helper);
  }
  REQUIRE(sched_setaffinity(0, sizeof before, &before) == 0);
}

// The hand-over spins for a while and then sleeps: mix quick calls with pauses longer than the
// spin budget on either side, so both the spinning and the sleeping paths of both threads run.
// A lost wake-up hangs this test (ctest's timeout then fails it).
TEST_CASE("many hand-overs, with pauses past the spin budget on either side, all complete") {
  sac::PairRunner runner(2);
  std::uint64_t sum_first = 0, sum_second = 0;
  constexpr int n = 3000;
  for (int i = 0; i < n; ++i) {
    const bool pause_first = i % 97 == 3, pause_second = i % 89 == 5, pause_between = i % 83 == 7;
    runner.run(
        [&] {
          if (pause_first) std::this_thread::sleep_for(std::chrono::microseconds(400));
          sum_first += std::uint64_t(i);
        },
        [&] {
          if (pause_second) std::this_thread::sleep_for(std::chrono::microseconds(400));
          sum_second += std::uint64_t(i);
        });
    if (pause_between) std::this_thread::sleep_for(std::chrono::microseconds(400));
  }
  const std::uint64_t expected = std::uint64_t(n) * (n - 1) / 2;
  CHECK(sum_first == expected);
  CHECK(sum_second == expected);
}

// Busy work of a few microseconds on either side, uneven, so that each side often waits for the
// other just past where spinning turns into sleeping (where a lost wake-up shows up).
TEST_CASE("uneven busy tasks of a few microseconds hand over without loss") {
  sac::PairRunner runner(2);
  sac::Rng rng(7);
  volatile double sink_first = 0, sink_second = 0;  // one per side: the two tasks share no data
  std::uint64_t done_first = 0, done_second = 0;
  for (int i = 0; i < 20000; ++i) {
    const std::uint64_t a = rng.below(20000), b = rng.below(20000);
    runner.run([&] { busy(a, sink_first); ++done_first; }, [&] { busy(b, sink_second); ++done_second; });
  }
  CHECK(done_first == 20000);
  CHECK(done_second == 20000);
}

TEST_CASE("copies and moves keep a working helper; threads must be 1 or 2") {
  sac::PairRunner a(2);
  sac::PairRunner b = a;
  sac::PairRunner c = std::move(a);
  int x = 0, y = 0;
  b.run([&] { x += 1; }, [&] { y += 1; });
  c.run([&] { x += 1; }, [&] { y += 1; });
  CHECK(x == 2);
  CHECK(y == 2);
  CHECK(b.threads() == 2);
  CHECK(c.threads() == 2);
  const sac::test::ThrowOnContract throwing;
  CHECK_THROWS_AS(sac::PairRunner(3), sac::test::ContractBroken);
  CHECK_THROWS_AS(sac::PairRunner(0), sac::test::ContractBroken);
}
