// Runs two independent tasks at once: one on the calling thread, one on a persistent helper
// thread, with no allocation per call (the hot path's rule). With one thread both run on the
// caller, in order. Tasks must not throw. Results do not depend on the thread count when the two
// tasks touch disjoint data, which is how the agent uses it.
//
// Each side spins on an atomic for up to kSpinBudget (a hand-over then costs well under a
// microsecond), then sleeps on a condition variable. The sleeping path is a mutex and a
// condition variable, not std::atomic::wait: libstdc++ 12's atomic wait can lose a wake-up, and
// did here (both threads asleep in futex_wait until a debugger's signal woke them).
module;
#include <atomic>
#include <chrono>
#include <condition_variable>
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

  /// Runs `first` on this thread and `second` on the helper, returning when both are done.
  template <class First, class Second>
  void run(First&& first, Second&& second) {
    if (!state_) {
      first();
      second();
      return;
    }
    State& s = *state_;
    s.task = [](void* ctx) { (*static_cast<std::remove_reference_t<Second>*>(ctx))(); };
    s.context = &second;
    s.set(kWork);
    first();
    s.await([](int p) { return p == kDone; });
    s.phase.store(kIdle, std::memory_order_relaxed);  // only this thread reads it until the next set()
  }

 private:
  static constexpr int kIdle = 0, kWork = 1, kDone = 2, kStop = 3;
  static constexpr std::chrono::microseconds kSpinBudget{200};

  struct State {
    std::atomic<int> phase{kIdle};
    std::atomic<int> sleepers{0};
    std::mutex mutex;
    std::condition_variable woken;
    void (*task)(void*) = nullptr;
    void* context = nullptr;
    std::thread thread;

    // Publishes a phase and wakes a sleeping waiter. With seq_cst on phase and sleepers, either
    // the waiter sees the new phase before it sleeps or this side sees the sleeper (and then
    // notifies under the mutex, after the waiter has started waiting or before it checks again).
    void set(int p) {
      phase.store(p, std::memory_order_seq_cst);
      if (sleepers.load(std::memory_order_seq_cst) > 0) {
        { const std::lock_guard<std::mutex> lock(mutex); }
        woken.notify_all();
      }
    }
    // Returns the phase once done(phase) holds: spins up to kSpinBudget, then sleeps.
    template <class Done>
    int await(Done done) {
      const std::chrono::steady_clock::time_point start = std::chrono::steady_clock::now();
      for (unsigned spin = 1;; ++spin) {
        const int p = phase.load(std::memory_order_acquire);
        if (done(p)) return p;
        relax();
        if ((spin & 63) == 0 && std::chrono::steady_clock::now() - start > kSpinBudget) break;
      }
      sleepers.fetch_add(1, std::memory_order_seq_cst);
      std::unique_lock<std::mutex> lock(mutex);
      int p = phase.load(std::memory_order_seq_cst);
      while (!done(p)) {
        woken.wait(lock);
        p = phase.load(std::memory_order_seq_cst);
      }
      lock.unlock();
      sleepers.fetch_sub(1, std::memory_order_seq_cst);
      return p;
    }
    // Tells the core a spin-wait is under way (keeps it from starving its hyperthread sibling).
    static void relax() noexcept {
#if defined(__x86_64__) || defined(__i386__)
      __builtin_ia32_pause();
#endif
    }
  };

  static void work(State& s) {
    for (;;) {
      if (s.await([](int p) { return p == kWork || p == kStop; }) == kStop) return;
      s.task(s.context);
      s.set(kDone);
    }
  }
  void stop() noexcept {
    if (!state_) return;
    state_->set(kStop);
    state_->thread.join();
    state_.reset();
  }
  std::unique_ptr<State> state_;
};

}  // namespace sac
