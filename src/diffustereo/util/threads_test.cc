#include "diffustereo/util/threads.h"

#include <gtest/gtest.h>

#include <atomic>
#include <stdexcept>
#include <vector>

namespace diffustereo {
namespace {

TEST(Threads, ParallelForVisitsEachIndexOnce) {
  std::vector<std::atomic<int>> hits(1000);
  ParallelFor(1000, [&](int64_t i) { hits[i]++; });
  for (const auto& h : hits) EXPECT_EQ(h.load(), 1);
}

TEST(Threads, ParallelForRethrows) {
  EXPECT_THROW(ParallelFor(100,
                           [](int64_t i) {
                             if (i == 37) throw std::runtime_error("x");
                           }),
               std::runtime_error);
}

TEST(Threads, NumThreadsHonoursRequest) {
  EXPECT_EQ(NumThreads(3), 3);
  EXPECT_GE(NumThreads(0), 1);
}

}  // namespace
}  // namespace diffustereo
