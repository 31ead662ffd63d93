// Thread count and a parallel loop (OpenMP underneath).
#pragma once

#include <cstdint>
#include <functional>

namespace diffustereo {

// Threads to use: `requested` if > 0, else the core count.
int NumThreads(int requested = 0);

// Index of the calling thread inside ParallelFor, in [0, NumThreads(n)).
int ThreadIndex();

// Calls body(i) for i in [0, n), in parallel with dynamic scheduling. The first
// exception thrown by a body is rethrown after the loop.
void ParallelFor(int64_t n, const std::function<void(int64_t)>& body,
                 int num_threads = 0);

}  // namespace diffustereo
