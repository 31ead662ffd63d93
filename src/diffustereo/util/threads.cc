#include "diffustereo/util/threads.h"

#include <omp.h>

#include <atomic>
#include <cstdlib>
#include <exception>
#include <mutex>
#include <thread>

#include "diffustereo/util/interrupt.h"

namespace diffustereo {

int NumThreads(int requested) {
  if (requested > 0) return requested;
  // OMP_NUM_THREADS caps every pool (ours, Open3D's, torch's) alike.
  if (const char* env = std::getenv("OMP_NUM_THREADS")) {
    const int n = std::atoi(env);
    if (n > 0) return n;
  }
  const unsigned hw = std::thread::hardware_concurrency();
  return hw > 0 ? static_cast<int>(hw) : 1;
}

int ThreadIndex() { return omp_get_thread_num(); }

void ParallelFor(int64_t n, const std::function<void(int64_t)>& body,
                 int num_threads) {
  std::exception_ptr error;
  std::atomic<bool> failed{false};
  std::mutex mutex;
#pragma omp parallel for schedule(dynamic, 1) \
    num_threads(NumThreads(num_threads))
  for (int64_t i = 0; i < n; ++i) {
    if (failed.load(std::memory_order_relaxed)) continue;
    try {
      ThrowIfInterrupted();
      body(i);
    } catch (...) {
      std::lock_guard<std::mutex> lock(mutex);
      if (!error) error = std::current_exception();
      failed = true;
    }
  }
  if (error) std::rethrow_exception(error);
}

}  // namespace diffustereo
