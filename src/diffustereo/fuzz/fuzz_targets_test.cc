// Replays the seed corpus and every input a fuzzer crashed on. Seeds named
// ok_* must be accepted and bad_* refused with an Error; regressions only
// must not crash or throw anything else (under ASan in CI).
#include "diffustereo/fuzz/fuzz_targets.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>

#include "diffustereo/util/file.h"

namespace diffustereo {

// gtest prints the parameter in test names and failures.
void PrintTo(const FuzzTarget& target, std::ostream* os) { *os << target.name; }

namespace {

const fs::path kDir = DIFFUSTEREO_FUZZ_DIR;

std::vector<fs::path> Files(const fs::path& dir) {
  std::vector<fs::path> files;
  std::error_code ec;
  if (fs::is_directory(dir, ec))
    for (const auto& e : fs::directory_iterator(dir))
      if (e.is_regular_file()) files.push_back(e.path());
  std::sort(files.begin(), files.end());
  return files;
}

bool RunOn(const FuzzTarget& target, const fs::path& file) {
  const std::string bytes = ReadFile(file);
  return target.run(reinterpret_cast<const uint8_t*>(bytes.data()),
                    bytes.size());
}

class FuzzReplay : public ::testing::TestWithParam<FuzzTarget> {};

TEST_P(FuzzReplay, SeedsGiveTheirKnownAnswer) {
  const FuzzTarget& target = GetParam();
  const auto files = Files(kDir / "corpus" / target.name);
  int ok = 0, bad = 0;
  for (const fs::path& file : files) {
    const std::string name = file.filename().string();
    SCOPED_TRACE(file.string());
    if (name.rfind("ok_", 0) == 0) {
      EXPECT_TRUE(RunOn(target, file)) << "refused a valid seed";
      ++ok;
    } else if (name.rfind("bad_", 0) == 0) {
      EXPECT_FALSE(RunOn(target, file)) << "accepted a broken seed";
      ++bad;
    }
  }
  // A corpus of only refusals would fuzz nothing but the first check.
  EXPECT_GE(ok, 1) << target.name;
  EXPECT_GE(bad, 1) << target.name;
}

TEST_P(FuzzReplay, CrashInputsAreHandled) {
  const FuzzTarget& target = GetParam();
  for (const fs::path& file : Files(kDir / "regressions" / target.name)) {
    SCOPED_TRACE(file.string());
    RunOn(target, file);  // a crash or a non-Error exception fails the test
  }
}

INSTANTIATE_TEST_SUITE_P(Parsers, FuzzReplay,
                         ::testing::ValuesIn(FuzzTargets()),
                         [](const auto& info) {
                           return std::string(info.param.name);
                         });

}  // namespace
}  // namespace diffustereo
