// Internal helper: a chunked parallel loop over [0, n) with cooperative
// cancellation, for the stages' hot loops.
#ifndef GAGA_CORE_PARALLEL_H_
#define GAGA_CORE_PARALLEL_H_

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <thread>
#include <vector>

#include "core/explore.h"

namespace gaga::internal {

// Calls fn(begin, end) over chunks of [0, n) on `threads` workers (<= 1: the
// caller's thread). Stops handing out chunks once control is cancelled, and
// then sets *cancelled. fn must be safe to call concurrently on disjoint ranges.
template <typename Fn>
void ParallelFor(int threads, int64_t n, int64_t chunk, const StageControl& control, std::atomic<bool>* cancelled,
                 Fn&& fn) {
  std::atomic<int64_t> next{0};
  auto worker = [&]() {
    while (true) {
      const int64_t begin = next.fetch_add(chunk);
      if (begin >= n || cancelled->load(std::memory_order_relaxed)) return;
      if (control.IsCancelled()) {
        *cancelled = true;
        return;
      }
      fn(begin, std::min(n, begin + chunk));
    }
  };
  if (threads <= 1) {
    worker();
    return;
  }
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t) pool.emplace_back(worker);
  for (auto& t : pool) t.join();
}

}  // namespace gaga::internal

#endif  // GAGA_CORE_PARALLEL_H_
