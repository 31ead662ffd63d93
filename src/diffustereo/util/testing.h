// Helpers shared by the gtest suites (linked into tests only, as
// ds_util_testing): scratch directories and error capture.
#pragma once

#include <filesystem>
#include <functional>
#include <string>

namespace diffustereo {

// A fresh, empty directory for the running test (ctest runs tests in
// parallel): TMP/ds_<suite>_<test>[_<name>]_<pid>, suite and test cut to 24
// characters. Outside a test (e.g. in SetUpTestSuite) they read "setup". Every
// directory made is removed at exit when all tests passed, and kept for
// inspection otherwise.
std::filesystem::path TestDir(const std::string& name = "");

// The message of the diffustereo::Error that `f` throws, or "(no error)".
// Other exceptions propagate, so that the test fails on them.
std::string ErrorOf(const std::function<void()>& f);

// Whether `text` contains `part`.
bool Contains(const std::string& text, const std::string& part);

}  // namespace diffustereo
