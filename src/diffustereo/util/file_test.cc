#include "diffustereo/util/file.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <vector>

#include "diffustereo/util/error.h"
#include "diffustereo/util/testing.h"

namespace diffustereo {
namespace {

TEST(File, AtomicWriteReplacesAndLeavesNoTemp) {
  const fs::path dir = TestDir("atomic");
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
  const fs::path dir = TestDir("fail");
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

TEST(File, StaleTempFilesOfDeadWritersAreRemoved) {
  const fs::path dir = TestDir("stale");
  // pid 4194999 is above Linux's largest pid: its writer cannot be alive.
  const fs::path dead = dir / "a" / ".mesh.tmp.4194999.3.ply";
  const fs::path live = dir / ".mesh.tmp.1.0.ply";            // pid 1 is alive
  const fs::path other = dir / "a" / "mesh.tmp.4194999.ply";  // not ours
  for (const fs::path& p : {dead, live, other})
    WriteFileAtomic(p, std::string("x"));
  EXPECT_EQ(RemoveStaleTempFiles(dir), 1);
  EXPECT_FALSE(fs::exists(dead));
  EXPECT_TRUE(fs::exists(live));
  EXPECT_TRUE(fs::exists(other));
  EXPECT_EQ(RemoveStaleTempFiles(dir / "missing"), 0);
}

TEST(File, WritableDirectoryIsCreatedOrRefusedByName) {
  const fs::path dir = TestDir("writable");
  EXPECT_NO_THROW(RequireWritableDirectory(dir / "new" / "out"));
  EXPECT_TRUE(fs::is_directory(dir / "new" / "out"));
  WriteFileAtomic(dir / "file", std::string("x"));
  try {
    RequireWritableDirectory(dir / "file" / "out");
    FAIL() << "accepted a path below a file";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find((dir / "file" / "out").string()),
              std::string::npos)
        << e.what();
  }
  // The probe file does not stay.
  int entries = 0;
  for (const auto& e : fs::directory_iterator(dir / "new" / "out")) {
    (void)e;
    ++entries;
  }
  EXPECT_EQ(entries, 0);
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

TEST(File, NaturalOrderComparesDigitRunsAsNumbers) {
  std::vector<std::string> names = {"frame10", "frame9", "0003", "10",
                                    "2",       "b",      "a1",   "a01x"};
  std::sort(names.begin(), names.end(), NaturalLess);
  EXPECT_EQ(names, (std::vector<std::string>{"2", "0003", "10", "a1", "a01x",
                                             "b", "frame9", "frame10"}));
}

}  // namespace
}  // namespace diffustereo
