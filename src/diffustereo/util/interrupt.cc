#include "diffustereo/util/interrupt.h"

#include <fmt/format.h>

#include <atomic>
#include <csignal>
#include <cstring>

namespace diffustereo {

namespace {

std::atomic<int> g_signal{0};

extern "C" void OnSignal(int signal) {
  if (g_signal.exchange(signal) != 0) {
    // Second signal: the user insists. Temp files may stay behind; the next
    // run removes them.
    std::signal(signal, SIG_DFL);
    std::raise(signal);
  }
}

}  // namespace

Interrupted::Interrupted(int signal)
    : std::runtime_error(fmt::format("interrupted by {}", strsignal(signal))),
      signal_(signal) {}

void InstallInterruptHandlers() {
  struct sigaction action {};
  action.sa_handler = OnSignal;
  sigemptyset(&action.sa_mask);
  action.sa_flags = SA_RESTART;  // libraries need not see EINTR
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
  std::signal(SIGXFSZ, SIG_IGN);
}

int InterruptSignal() { return g_signal.load(std::memory_order_relaxed); }

void ThrowIfInterrupted() {
  const int signal = InterruptSignal();
  if (signal != 0) throw Interrupted(signal);
}

void RequestInterrupt(int signal) { g_signal = signal; }

}  // namespace diffustereo
