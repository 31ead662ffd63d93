// Errors: `Error` for bad user data (the message names the file and the
// problem; the CLI prints it and exits non-zero), `DS_CHECK` for invariants.
#pragma once

#include <fmt/format.h>

#include <stdexcept>
#include <string>

namespace diffustereo {

// Bad input or an environment problem the user can fix.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// A broken invariant: a bug in diffustereo, not in the user's data.
class InternalError : public std::logic_error {
 public:
  using std::logic_error::logic_error;
};

template <typename... Args>
[[noreturn]] void Fail(fmt::format_string<Args...> format, Args&&... args) {
  throw Error(fmt::format(format, std::forward<Args>(args)...));
}

}  // namespace diffustereo

#define DS_CHECK(cond)                                                      \
  do {                                                                      \
    if (!(cond))                                                            \
      throw ::diffustereo::InternalError(::fmt::format(                     \
          "internal check failed: {} ({}:{})", #cond, __FILE__, __LINE__)); \
  } while (0)
