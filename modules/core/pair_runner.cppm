// Runs two independent tasks at once: one on the calling thread, one on a persistent helper
// thread, with no allocation per call (the hot path's rule). With one thread both run on the
// caller, in order. Tasks must not throw. Results do not depend on the thread count when the two
// tasks touch disjoint data, which is how the twin critics use it.
module;
#include <atomic>
#include <memory>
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
    s.phase.store(kWork, std::memory_order_release);
    s.phase.notify_one();
    first();
    for (int spin = 0;; ++spin) {  // spin briefly: the two halves usually finish close together
      const int p = s.phase.load(std::memory_order_acquire);
      if (p == kDone) break;
      if (spin > 4000) s.phase.wait(p, std::memory_order_acquire);
    }
    s.phase.store(kIdle, std::memory_order_relaxed);
  }

 private:
  static constexpr int kIdle = 0, kWork = 1, kDone = 2, kStop = 3;
  struct State {
    std::atomic<int> phase{kIdle};
    void (*task)(void*) = nullptr;
    void* context = nullptr;
    std::thread thread;
  };
  static void work(State& s) {
    for (;;) {
      int p = s.phase.load(std::memory_order_acquire);
      for (int spin = 0; p != kWork && p != kStop; ++spin) {
        if (spin > 4000) s.phase.wait(p, std::memory_order_acquire);
        p = s.phase.load(std::memory_order_acquire);
      }
      if (p == kStop) return;
      s.task(s.context);
      s.phase.store(kDone, std::memory_order_release);
      s.phase.notify_one();
    }
  }
  void stop() noexcept {
    if (!state_) return;
    state_->phase.store(kStop, std::memory_order_release);
    state_->phase.notify_one();
    state_->thread.join();
    state_.reset();
  }
  std::unique_ptr<State> state_;
};

}  // namespace sac
