// The wall clock as the server records it: milliseconds since the Unix epoch
// (job and model timestamps, Slurm task times), and the monotonic clock for
// durations. Header-only, no dependencies, so the lowest layer that records
// a time (storage/) and everything above it (common/clock.h) share it.
// Thread-safe.
#ifndef GAGA_STORAGE_CLOCK_H_
#define GAGA_STORAGE_CLOCK_H_

#include <chrono>
#include <cstdint>

namespace gaga {

inline int64_t NowMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

// Seconds on the monotonic clock (for durations only, not a date).
inline double SteadySeconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

}  // namespace gaga

#endif  // GAGA_STORAGE_CLOCK_H_
