#include "diffustereo/util/file.h"

#include <gtest/gtest.h>

#include "diffustereo/util/error.h"

namespace diffustereo {
namespace {

fs::path TempDir(const std::string& name) {
  fs::path dir = fs::temp_directory_path() /
                 ("ds_util_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

TEST(File, AtomicWriteReplacesAndLeavesNoTemp) {
  const fs::path dir = TempDir("atomic");
  const fs::path path = dir / "sub" / "a.txt";
  WriteFileAtomic(path, std::string("first"));
  WriteFileAtomic(path, std::string("second"));
  EXPECT_EQ(ReadFile(path), "second");
  int entries = 0;
  for (const auto& e : fs::directory_iterator(dir / "sub")) {
    (void)e;
    ++entries;
  }
  EXPECT_EQ(entries, 1);
}

TEST(File, FailedWriteKeepsOldFileAndRemovesTemp) {
  const fs::path dir = TempDir("fail");
  const fs::path path = dir / "a.txt";
  WriteFileAtomic(path, std::string("old"));
  EXPECT_THROW(WriteFileAtomic(path,
                               [](const fs::path& tmp) {
                                 WriteFileAtomic(tmp, std::string("partial"));
                                 throw Error("boom");
                               }),
               Error);
  EXPECT_EQ(ReadFile(path), "old");
  int entries = 0;
  for (const auto& e : fs::directory_iterator(dir)) {
    (void)e;
    ++entries;
  }
  EXPECT_EQ(entries, 1);
}

TEST(File, MissingFileNamesPath) {
  try {
    ReadFile("/nonexistent/dir/file.json");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/dir/file.json"),
              std::string::npos);
  }
}

TEST(File, LowerExtension) {
  EXPECT_EQ(LowerExtension("a/b.PNG"), ".png");
  EXPECT_EQ(LowerExtension("a/b"), "");
}

}  // namespace
}  // namespace diffustereo
