// Helpers shared by the quadrupedal benchmarks (not a library: header only).
#ifndef GAGA_BENCH_BENCH_UTIL_H_
#define GAGA_BENCH_BENCH_UTIL_H_

#include <chrono>
#include <cstdint>
#include <cstring>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <optional>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/model.h"
#include "server/spec/model_io.h"

namespace gaga::bench {

// FNV-1a over 64-bit words, for printed result digests (equal digests:
// bit-identical results).
struct Fnv {
  uint64_t h = 0xcbf29ce484222325ULL;
  void Add(uint64_t v) {
    for (int k = 0; k < 8; ++k) {
      h ^= (v >> (8 * k)) & 0xff;
      h *= 0x100000001b3ULL;
    }
  }
  void Add(double x) {
    uint64_t b;
    std::memcpy(&b, &x, sizeof b);
    Add(b);
  }
};

// Steady-clock seconds.
inline double Now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// CPU-seconds of this process (every thread): on a loaded machine wall
// times stretch, these much less.
inline double CpuNow() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

// The hind step (hip heights) a model's study files walk at, where the
// model's default does not organize: the reptile's 2.2 cannot walk, its
// studies use 0.3 (studies/05-ipsilateral-phase). Unset for the others.
inline std::optional<double> StudyStepHipHeights(const std::string& model) {
  if (model == "reptile") return 0.3;
  return std::nullopt;
}

// Prints `s` and exits 1 unless it is OK.
inline void CheckOrExit(const absl::Status& s) {
  if (s.ok()) return;
  std::fprintf(stderr, "%s\n", s.ToString().c_str());
  std::exit(1);
}

// The built-in quadruped `name` (always OK), or exit 2 naming it.
inline absl::StatusOr<Model> LoadQuadrupedOrExit(const std::string& name) {
  absl::StatusOr<Model> model = LoadModel(name);
  if (!model.ok() || !model->IsQuadruped()) {
    std::fprintf(stderr, "%s: not a built-in quadruped\n", name.c_str());
    std::exit(2);
  }
  return model;
}

}  // namespace gaga::bench

#endif  // GAGA_BENCH_BENCH_UTIL_H_
