// The server's clock (NowMs: wall milliseconds since the Unix epoch;
// SteadySeconds: the monotonic clock, for durations) for the layers above
// storage/. It is storage/clock.h's, the one clock of the tree: storage/
// sits below common/ and records times too. Header-only; thread-safe.
#ifndef GAGA_COMMON_CLOCK_H_
#define GAGA_COMMON_CLOCK_H_

#include "storage/clock.h"

#endif  // GAGA_COMMON_CLOCK_H_
