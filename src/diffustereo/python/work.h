// Long library work called from Python: the GIL released, Ctrl-C asking the
// library to stop at its next safe point (KeyboardInterrupt), and Python
// callbacks that may be called from any thread and may raise.
#pragma once

#include <pybind11/pybind11.h>

#include <csignal>
#include <exception>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>

namespace diffustereo::python {

namespace py = pybind11;

// Progress as the Python API reports it: a message and the fraction done
// (None when unknown).
using ProgressFn = std::function<void(const std::string&, double)>;

// Construct with the GIL held; the work runs between construction and
// Finish(). Finish rethrows the first exception a callback raised, else
// turns an Interrupted into KeyboardInterrupt.
class LongWork {
 public:
  LongWork();
  ~LongWork();
  LongWork(const LongWork&) = delete;
  LongWork& operator=(const LongWork&) = delete;

  // A callback into `callable` (None: an empty function). Must be made
  // before Release().
  ProgressFn Progress(const py::object& callable);

  // Releases the GIL and installs the SIGINT handler (main thread only).
  void Release();

  // Runs `work` released; exceptions out of it are translated.
  template <typename F>
  auto Run(F&& work) -> decltype(work()) {
    Release();
    try {
      if constexpr (std::is_void_v<decltype(work())>) {
        work();
        Reacquire();
        RethrowCallbackError();
      } else {
        auto result = work();
        Reacquire();
        RethrowCallbackError();
        return result;
      }
    } catch (...) {
      Reacquire();
      RethrowCallbackError();
      throw;
    }
  }

 private:
  struct State {
    std::mutex mutex;
    std::exception_ptr error;  // first exception a callback raised
  };
  void Reacquire();
  void RethrowCallbackError();

  std::shared_ptr<State> state_ = std::make_shared<State>();
  std::optional<py::gil_scoped_release> release_;
  bool handler_installed_ = false;
  struct sigaction previous_ {};
};

}  // namespace diffustereo::python
