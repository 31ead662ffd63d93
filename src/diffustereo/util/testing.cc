#include "diffustereo/util/testing.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <mutex>
#include <system_error>
#include <vector>

#include "diffustereo/util/error.h"

namespace diffustereo {
namespace {

class CreatedDirs {
 public:
  void Add(const std::filesystem::path& dir) {
    std::lock_guard<std::mutex> lock(mutex_);
    dirs_.push_back(dir);
  }
  ~CreatedDirs() {
    const auto* unit = ::testing::UnitTest::GetInstance();
    if (!unit || !unit->Passed()) return;
    std::error_code ec;
    for (const auto& d : dirs_) std::filesystem::remove_all(d, ec);
  }

 private:
  std::mutex mutex_;
  std::vector<std::filesystem::path> dirs_;
};

CreatedDirs& Created() {
  static CreatedDirs created;
  return created;
}

}  // namespace

std::filesystem::path TestDir(const std::string& name) {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  // Names cut to 24 characters: a socket path (e.g. munge's, in the Slurm
  // tests) must stay under 108 bytes.
  std::string id = info ? std::string(info->test_suite_name()).substr(0, 24) +
                              "_" + std::string(info->name()).substr(0, 24)
                        : std::string("setup");
  if (!name.empty()) id += "_" + name;
  for (char& c : id)
    if (c == '/' || c == ' ') c = '_';
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() /
      ("ds_" + id + "_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  Created().Add(dir);
  return dir;
}

std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "(no error)";
}

bool Contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

}  // namespace diffustereo
