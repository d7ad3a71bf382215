// Runs two independent tasks at once: one on the calling thread, one on a persistent helper
// thread, with no allocation per call (the hot path's rule). With one thread both run on the
// caller, in order. Tasks must not throw. Results do not depend on the thread count when the two
// tasks touch disjoint data, which is how the agent uses it.
//
// The second task goes to whichever thread takes it first: the helper when it is awake and on a
// core, otherwise the caller, once its own task is done. So a helper that is asleep, or waiting for a
// core that other processes hold, costs the caller no wait; the tasks run there one after the other,
// as with one thread, and the results are the same.
//
// Each side spins on an atomic for up to kSpinBudget, then sleeps on a condition variable. After
// the first kPauseSpins rounds (about 37 us of pauses here) each round yields the core instead:
// alone on the machine that returns at once, but when other processes' threads wait for the core
// (two `sac train --threads 2` runs at once on two cores) they get it instead of a spinning
// thread. Two such runs then took 5.7 s instead of 7.4, and two of --threads 1 5.5 s
// (docs/benchmarks.md, fifteenth session; yielding after 4.6 us cost the hidden-64 update 2.5%). A
// hand-over and back costs 0.2-1.3 us on this machine kind (sac_bench PairRunner/hand_over; the
// cost of moving a cache line between its two cores varies that much from hour to hour), about
// twice a bare cache-line round trip: the seq_cst stores that keep the sleeping path from losing a
// wake-up each wait for the line. The sleeping path is a mutex and a
// condition variable, not std::atomic::wait: libstdc++ 12's atomic wait can lose a wake-up, and
// did here (both threads asleep in futex_wait until a debugger's signal woke them).
module;
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <thread>
#include <type_traits>

export module sac.core:pair_runner;

import :contract;

export namespace sac {

/// Two-task fork/join over a dedicated helper thread (threads = 2) or none (threads = 1).
class PairRunner {
 public:
  /// A runner with 1 (no helper) or 2 threads.
  explicit PairRunner(int threads = 1) {
    expects(threads == 1 || threads == 2, "PairRunner: threads must be 1 or 2");
    if (threads == 2) {
      state_ = std::make_unique<State>();
      state_->thread = std::thread([s = state_.get()] { work(*s); });
    }
  }
  /// A copy has its own helper thread (value semantics: nothing is shared).
  PairRunner(const PairRunner& other) : PairRunner(other.threads()) {}
  /// Becomes a runner with the other's thread count.
  PairRunner& operator=(const PairRunner& other) {
    if (this != &other && threads() != other.threads()) *this = PairRunner(other.threads());
    return *this;
  }
  /// Takes over the helper thread.
  PairRunner(PairRunner&&) noexcept = default;
  /// Takes over the helper thread (stopping its own first).
  PairRunner& operator=(PairRunner&& other) noexcept {
    if (this != &other) {
      stop();
      state_ = std::move(other.state_);
    }
    return *this;
  }
  ~PairRunner() { stop(); }

  /// 1 or 2.
  [[nodiscard]] int threads() const noexcept { return state_ ? 2 : 1; }

  /// Runs `first` on this thread and `second` on the helper (or here after `first`, when the
  /// helper has not taken it by then), returning when both are done.
  template <class First, class Second>
  void run(First&& first, Second&& second) {
    if (!state_) {
      first();
      second();
      return;
    }
    State& s = *state_;
    const std::uint64_t n = s.requested.load(std::memory_order_relaxed) + 1;  // this thread is the only writer
    s.task = [](void* ctx) { (*static_cast<std::remove_reference_t<Second>*>(ctx))(); };
    s.context = &second;
    s.publish(s.requested, n);
    first();
    if (s.claim(n)) {  // the helper has not taken it (asleep, or off the core): run it here
      second();
      return;
    }
    (void)s.await(s.finished, [n](std::uint64_t f) { return f == n; });
  }

 private:
  static constexpr std::uint64_t kStop = std::uint64_t{1} << 63;  // in `requested`: the helper returns
  static constexpr std::chrono::microseconds kSpinBudget{200};
  static constexpr unsigned kPauseSpins = 2048;  // spin rounds with a pause, before the rounds that yield

  // Each direction has its own cache line: the caller's line carries the request count and the
  // task (one miss on the helper brings both), the helper's the claim and finished counts. The
  // helper claims a task in its own line, so a hand-over stays one line transfer each way; the
  // caller writes that line only when it comes to claim the task itself, after its own task.
  struct State {
    alignas(64) std::atomic<std::uint64_t> requested{0};  // tasks handed over (| kStop: stop)
    void (*task)(void*) = nullptr;
    void* context = nullptr;
    alignas(64) std::atomic<std::uint64_t> claimed{0};   // the last task taken, by either thread
    std::atomic<std::uint64_t> finished{0};              // tasks done by the helper
    alignas(64) std::atomic<int> sleepers{0};            // threads asleep (or about to be) on `woken`
    std::mutex mutex;
    std::condition_variable woken;
    std::thread thread;

    // Takes task n for the calling thread, unless the other thread took it first. Task n - 1 was
    // taken before task n was handed over, so `claimed` is n - 1 until one of the two takes n.
    bool claim(std::uint64_t n) {
      std::uint64_t expected = n - 1;
      return claimed.compare_exchange_strong(expected, n, std::memory_order_acq_rel, std::memory_order_relaxed);
    }
    // Publishes a count and wakes a sleeping waiter. With seq_cst on the count and on sleepers,
    // either the waiter sees the new count before it sleeps or this side sees the sleeper (and
    // then notifies under the mutex, after the waiter has started waiting or before it checks again).
    void publish(std::atomic<std::uint64_t>& word, std::uint64_t value) {
      word.store(value, std::memory_order_seq_cst);
      if (sleepers.load(std::memory_order_seq_cst) > 0) {
        { const std::lock_guard<std::mutex> lock(mutex); }
        woken.notify_all();
      }
    }
    // Returns the word once done(word) holds: spins up to kSpinBudget, then sleeps.
    template <class Done>
    std::uint64_t await(const std::atomic<std::uint64_t>& word, Done done) {
      const std::chrono::steady_clock::time_point start = std::chrono::steady_clock::now();
      for (unsigned spin = 1;; ++spin) {
        const std::uint64_t v = word.load(std::memory_order_acquire);
        if (done(v)) return v;
        const bool yielding = spin >= kPauseSpins;
        if (yielding) {
          std::this_thread::yield();  // sched_yield: the core goes to another runnable thread, if any
        } else {
          relax();
        }
        // The clock every 64 pauses; after every yield, which may have given the core away for a while.
        if ((yielding || (spin & 63) == 0) && std::chrono::steady_clock::now() - start > kSpinBudget) break;
      }
      sleepers.fetch_add(1, std::memory_order_seq_cst);
      std::unique_lock<std::mutex> lock(mutex);
      std::uint64_t v = word.load(std::memory_order_seq_cst);
      while (!done(v)) {
        woken.wait(lock);
        v = word.load(std::memory_order_seq_cst);
      }
      lock.unlock();
      sleepers.fetch_sub(1, std::memory_order_seq_cst);
      return v;
    }
    // Tells the core a spin-wait is under way (keeps it from starving its hyperthread sibling).
    static void relax() noexcept {
#if defined(__x86_64__) || defined(__i386__)
      __builtin_ia32_pause();
#endif
    }
  };

  static void work(State& s) {
    std::uint64_t seen = 0;
    for (;;) {
      const std::uint64_t r = s.await(s.requested, [seen](std::uint64_t v) { return v != seen; });
      if ((r & kStop) != 0) return;
      seen = r;
      if (!s.claim(r)) continue;  // the caller ran it (and may already have handed over the next)
      s.task(s.context);
      s.publish(s.finished, r);
    }
  }
  void stop() noexcept {
    if (!state_) return;
    state_->publish(state_->requested, kStop);
    state_->thread.join();
    state_.reset();
  }
  std::unique_ptr<State> state_;
};

}  // namespace sac
