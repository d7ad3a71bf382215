// Ctrl-C (SIGINT) and SIGTERM during `sac train` and `sac ablate`: the runs under way save their
// checkpoint and logs at the next look (every interrupt_check_steps steps) and stop, so that an
// interrupted run resumes where it stopped instead of losing everything after its last checkpoint.
#pragma once
#include <signal.h>

#include <atomic>

namespace sac_cli {

/// Steps a run takes between two looks at an interrupt: at most about 0.3 s of training at hidden
/// 256 on one thread. Chunking a run changes none of its bits (Trainer::run continues exactly).
inline constexpr long long interrupt_check_steps = 100;

namespace detail {
static_assert(std::atomic<int>::is_always_lock_free, "the signal handler stores to a lock-free atomic");
inline std::atomic<int> stop_signal{0};
}  // namespace detail

/// The signal that asked the runs to stop (SIGINT or SIGTERM), or 0.
inline int stop_signal() noexcept { return detail::stop_signal.load(std::memory_order_relaxed); }

/// From now on, a first SIGINT or SIGTERM asks the runs to stop (stop_signal()); a second one
/// ends the process as it would have without this handler (SA_RESETHAND).
inline void stop_runs_on_signals() {
  struct sigaction action {};
  action.sa_handler = [](int signal_number) { detail::stop_signal.store(signal_number, std::memory_order_relaxed); };
  sigemptyset(&action.sa_mask);
  action.sa_flags = SA_RESETHAND;
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
}

/// "SIGINT" or "SIGTERM" (the two stop_runs_on_signals() handles), else "a signal".
inline const char* signal_name(int signal_number) noexcept {
  return signal_number == SIGINT ? "SIGINT" : signal_number == SIGTERM ? "SIGTERM" : "a signal";
}

/// The exit code of a process stopped by `signal_number`, as a shell reports it: 128 + the signal.
inline int exit_code_for(int signal_number) noexcept { return 128 + signal_number; }

}  // namespace sac_cli
