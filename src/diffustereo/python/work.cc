#include "diffustereo/python/work.h"

#include <cmath>

#include "diffustereo/util/interrupt.h"

namespace diffustereo::python {

namespace {

extern "C" void AskToStop(int signal) { RequestInterrupt(signal); }

bool OnMainThread() {
  const py::module_ threading = py::module_::import("threading");
  return threading.attr("current_thread")().is(threading.attr("main_thread")());
}

}  // namespace

LongWork::LongWork() {
  RequestInterrupt(0);
  if (OnMainThread()) {
    struct sigaction action {};
    action.sa_handler = AskToStop;
    sigemptyset(&action.sa_mask);
    action.sa_flags = SA_RESTART;
    handler_installed_ = sigaction(SIGINT, &action, &previous_) == 0;
  }
}

LongWork::~LongWork() {
  Reacquire();
  if (handler_installed_) sigaction(SIGINT, &previous_, nullptr);
  RequestInterrupt(0);
}

ProgressFn LongWork::Progress(const py::object& callable) {
  if (callable.is_none()) return {};
  // Copies of the std::function (the library copies its options) must not
  // touch Python reference counts without the GIL: they share one holder,
  // released under the GIL.
  std::shared_ptr<py::object> fn(new py::object(callable), [](py::object* p) {
    py::gil_scoped_acquire gil;
    delete p;
  });
  std::weak_ptr<State> state = state_;
  return [fn, state](const std::string& message, double fraction) {
    const auto s = state.lock();
    if (!s) return;
    {
      std::lock_guard<std::mutex> lock(s->mutex);
      if (s->error) return;  // one error is enough
    }
    py::gil_scoped_acquire gil;
    try {
      if (fraction >= 0 && std::isfinite(fraction))
        (*fn)(message, fraction);
      else
        (*fn)(message, py::none());
    } catch (...) {
      std::lock_guard<std::mutex> lock(s->mutex);
      if (!s->error) s->error = std::current_exception();
      RequestInterrupt(SIGINT);  // stop the library at its next safe point
    }
  };
}

void LongWork::Release() {
  if (!release_) release_.emplace();
}

void LongWork::Reacquire() { release_.reset(); }

void LongWork::RethrowCallbackError() {
  std::exception_ptr error;
  {
    std::lock_guard<std::mutex> lock(state_->mutex);
    error = state_->error;
    state_->error = nullptr;
  }
  if (error) std::rethrow_exception(error);
}

}  // namespace diffustereo::python
