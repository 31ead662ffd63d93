#include "diffustereo/util/interrupt.h"

#include <gtest/gtest.h>

#include <atomic>
#include <csignal>

#include "diffustereo/util/threads.h"

namespace diffustereo {
namespace {

TEST(Interrupt, ThrowsOnlyOnceASignalAsked) {
  RequestInterrupt(0);
  EXPECT_NO_THROW(ThrowIfInterrupted());
  RequestInterrupt(SIGTERM);
  try {
    ThrowIfInterrupted();
    FAIL() << "no throw";
  } catch (const Interrupted& e) {
    EXPECT_EQ(e.signal(), SIGTERM);
    EXPECT_NE(std::string(e.what()).find("interrupted"), std::string::npos);
  }
  RequestInterrupt(0);
}

TEST(Interrupt, ParallelForStopsBetweenItems) {
  std::atomic<int> done{0};
  RequestInterrupt(0);
  EXPECT_THROW(ParallelFor(
                   10000,
                   [&](int64_t i) {
                     if (i == 10) RequestInterrupt(SIGINT);
                     ++done;
                   },
                   2),
               Interrupted);
  RequestInterrupt(0);
  // Items started after the request do not run.
  EXPECT_LT(done.load(), 10000);
}

TEST(Interrupt, TheHandlerSetsTheFlag) {
  RequestInterrupt(0);
  InstallInterruptHandlers();
  std::raise(SIGINT);  // first signal: a request, not the end
  EXPECT_EQ(InterruptSignal(), SIGINT);
  RequestInterrupt(0);
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);
}

}  // namespace
}  // namespace diffustereo
