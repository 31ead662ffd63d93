// Interruption: SIGINT / SIGTERM ask long work to stop at its next safe point
// (between reverse steps, views, parallel work items), so finished outputs
// stay on disk, temp files are removed on the way out, and a re-run resumes.
#pragma once

#include <stdexcept>
#include <string>

namespace diffustereo {

// Thrown by ThrowIfInterrupted. Not an Error: handlers that turn bad data
// into warnings must not swallow it.
class Interrupted : public std::runtime_error {
 public:
  explicit Interrupted(int signal);
  int signal() const { return signal_; }

 private:
  int signal_;
};

// For the CLI: the first SIGINT / SIGTERM sets the flag; a second one ends
// the process at once. Also ignores SIGXFSZ, so a write past a file-size
// limit fails with an error (EFBIG) instead of killing the process.
void InstallInterruptHandlers();

// The signal that asked to stop, 0 if none.
int InterruptSignal();
inline bool InterruptRequested() { return InterruptSignal() != 0; }

// Throws Interrupted if a signal asked to stop.
void ThrowIfInterrupted();

// Behave as if `signal` arrived (0 clears): for tests, and for signal
// handlers of hosts such as the Python module. Async-signal-safe.
void RequestInterrupt(int signal);

}  // namespace diffustereo
