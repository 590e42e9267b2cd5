#pragma once
// SIGINT and SIGTERM end a training run with a checkpoint (resume it with --resume): at
// the next episode end, or online (--online) at the step in progress; a second signal
// ends the process at once.

#include <atomic>
#include <csignal>
#include <unistd.h>

namespace programs {

inline std::atomic<bool> stop_requested{false};
inline volatile std::sig_atomic_t stop_signal = 0;

inline void on_stop_signal(int signal) {
  stop_signal = signal;
  stop_requested.store(true);
  constexpr char message[] =
      "\nstopping with a checkpoint at the end of this episode (online: of this step); signal again to end at once\n";
  [[maybe_unused]] const auto written = ::write(STDERR_FILENO, message, sizeof(message) - 1);
}

// Installs the handler (one-shot: the signal's default action returns after it runs).
inline void stop_on_signals() {
  struct sigaction action {};
  action.sa_handler = on_stop_signal;
  action.sa_flags = SA_RESETHAND;
  sigemptyset(&action.sa_mask);
  ::sigaction(SIGINT, &action, nullptr);
  ::sigaction(SIGTERM, &action, nullptr);
}

// The exit code of a run a signal stopped: 128 + the signal, as a shell reports it.
inline int stopped_exit_code() { return 128 + static_cast<int>(stop_signal); }

}  // namespace programs
