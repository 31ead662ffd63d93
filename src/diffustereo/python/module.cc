// diffustereo._core: the library's errors as Python exceptions, then the
// bindings.
#include <pybind11/pybind11.h>

#include "diffustereo/python/bindings.h"
#include "diffustereo/util/error.h"
#include "diffustereo/util/interrupt.h"
#include "diffustereo/util/log.h"

namespace py = pybind11;

PYBIND11_MODULE(_core, m) {
  using namespace diffustereo;
  m.doc() = "diffustereo: multi-view human reconstruction (compiled core)";
  // Bad input -> ValueError, a broken invariant -> RuntimeError, a stop at a
  // safe point -> KeyboardInterrupt; the message is the library's.
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const Interrupted&) {
      PyErr_SetNone(PyExc_KeyboardInterrupt);
    } catch (const Error& e) {
      PyErr_SetString(PyExc_ValueError, e.what());
    } catch (const InternalError& e) {
      PyErr_SetString(PyExc_RuntimeError, e.what());
    }
  });
  m.def(
      "set_log_level",
      [](const std::string& level) {
        if (level == "debug")
          SetLogLevel(LogLevel::kDebug);
        else if (level == "info")
          SetLogLevel(LogLevel::kInfo);
        else if (level == "warning")
          SetLogLevel(LogLevel::kWarning);
        else if (level == "error")
          SetLogLevel(LogLevel::kError);
        else
          Fail("set_log_level: '{}' is not debug, info, warning or error",
               level);
      },
      py::arg("level"),
      "Messages the library writes to stderr: debug, info (default), "
      "warning or error.");
  python::BindGeometry(m);
  python::BindOptions(m);
  python::BindCapture(m);
  python::BindStages(m);
}
