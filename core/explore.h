// Explore Space: exhaustive sampling of a limb's range of motion (LROM) with the
// end effector fixed on the ground (docs/method.md §4, Appendix F).
#ifndef GAGA_CORE_EXPLORE_H_
#define GAGA_CORE_EXPLORE_H_

#include <atomic>
#include <cstdint>
#include <functional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/kinematics.h"
#include "core/model.h"

namespace gaga {

// Cooperative cancellation and progress for long stages. Both members are
// optional. `cancelled` is polled by every worker thread at least every few
// milliseconds; `on_progress` receives the stage's fraction done in [0, 1] and
// may be called from any worker thread (it must be thread-safe and cheap).
struct StageControl {
  const std::atomic<bool>* cancelled = nullptr;
  std::function<void(double fraction)> on_progress;

  bool IsCancelled() const { return cancelled && cancelled->load(std::memory_order_relaxed); }
};

// Which per-FDOF sample rule to use.
enum class SamplingRule {
  // §4 of the method spec (the default): ceil(a/r) values below neutral, the
  // neutral, ceil(b/r) values above it.
  kSpec,
  // The rule that reproduces the dissertation's Chapter III counts exactly for
  // the reptile, Apatosaurus and Triceratops tables: n = floor(|max - min| / r)
  // values (at least 1) evenly spaced over [-1, 1], both extremes included; the
  // neutral itself is sampled only when n is odd (n = 1 samples only it).
  kDissertation,
};

// How finely to sample each FDOF (§4).
struct SamplingParams {
  double angular_resolution_deg = 5.0;      // > 0
  double translational_resolution_cm = 5.0; // > 0, for translation-only FDOFs
  SamplingRule rule = SamplingRule::kSpec;
};

// Upper bound on the number of LROM samples one exploration may produce
// (24 bytes each: 2^28 samples is 6 GiB).
inline constexpr int64_t kMaxLimbSamples = int64_t{1} << 28;
// Where sample counts saturate (FdofSampleCount, SaturatingProduct): a count
// of kSampleCountCap means "at least that many", never an overflowed value.
inline constexpr int64_t kSampleCountCap = int64_t{1} << 62;

// The sampled values of every FDOF of a limb and the mixed-radix layout of the
// sample index: FDOF 0 (the first FDOF of the first joint) varies fastest.
// sample = sum_i digit_i * strides[i], digit_i in [0, counts[i]).
struct FdofGrid {
  std::vector<std::vector<double>> values;  // (n_fdof x counts[i]) normalised FDOF values in [-1, 1], ascending
  std::vector<int64_t> strides;             // (n_fdof) index stride of each FDOF
  std::vector<bool> translational;          // (n_fdof) sampled by the translational resolution
  int64_t total = 0;                        // product of the counts

  int FdofCount() const { return static_cast<int>(values.size()); }
  int Count(int fdof) const { return static_cast<int>(values[fdof].size()); }
  int Digit(int fdof, int64_t sample) const {
    return static_cast<int>((sample / strides[fdof]) % Count(fdof));
  }
  // Normalised value of FDOF `fdof` in sample `sample`.
  double Value(int fdof, int64_t sample) const { return values[fdof][Digit(fdof, sample)]; }
  // All FDOF values of a sample, written to out (size FdofCount()).
  void Decode(int64_t sample, std::span<double> out) const;
};

// Excursions a = |min - neutral| and b = |max - neutral| of one FDOF: the norm
// of the rotation part in degrees, or, for a translation-only FDOF (rotation
// equal in all three keyframes), of the translation part in cm.
struct FdofExcursion {
  double below;  // a
  double above;  // b
  bool translational;
};
FdofExcursion ComputeExcursion(const Fdof& fdof);

// The number of values SampleFdof gives for `fdof`, computed without
// building them and without overflow for any positive resolution (even
// 5e-324): saturates at kSampleCountCap.
int64_t FdofSampleCount(const Fdof& fdof, const SamplingParams& params);

// The product of counts, saturating at kSampleCountCap (0 if a count is <= 0).
int64_t SaturatingProduct(std::span<const int64_t> counts);

// The sampled values of one FDOF, ascending. Under SamplingRule::kSpec (§4):
// ceil(a/r) evenly spaced values in [-1, 0), the neutral 0, and ceil(b/r)
// values in (0, 1]; extremes and neutral are always included. Empty when
// FdofSampleCount exceeds kMaxLimbSamples (callers check the count first).
std::vector<double> SampleFdof(const Fdof& fdof, const SamplingParams& params);

// The grid from explicit per-FDOF value lists (each non-empty, in [-1, 1]).
// Fails with RESOURCE_EXHAUSTED if the product exceeds kMaxLimbSamples, naming
// `field` (e.g. "explore.angular_resolution_deg") as the parameter to coarsen.
absl::StatusOr<FdofGrid> MakeFdofGrid(std::vector<std::vector<double>> values, std::string_view field);

// The grid of a limb under the §4 rule. RESOURCE_EXHAUSTED naming
// explore.angular_resolution_deg when the saturating product of the counts
// exceeds kMaxLimbSamples (checked before any value list is built).
absl::StatusOr<FdofGrid> BuildFdofGrid(const Limb& limb, const SamplingParams& params);

// The explored LROM: one root pose per FDOF combination, struct-of-arrays.
// Sample s holds the combination grid.Decode(s).
struct LimbSpace {
  FdofGrid grid;
  std::vector<float> positions_cm;  // (n x 3) p_WR, root position in the world frame, cm
  std::vector<float> angles_rad;    // (n x 3) pitch, yaw, roll of the root relative to neutral, rad
  double hip_height_cm = 0;         // h of the neutral placement
  double neutral_foot_x_cm = 0;     // x of the fixed end effector (the foot print), cm
  SamplingParams sampling;          // how the grid was sampled

  int64_t size() const { return static_cast<int64_t>(positions_cm.size() / 3); }
};

struct ExploreOptions {
  int threads = 0;  // worker threads; 0 = hardware concurrency
  StageControl control;
};

// Fills *space with every sample of `grid` (the grid must belong to `limb`).
// Enumerates combinations in odometer order with cached prefix products of the
// precomputed inverse joint transforms, so a sample costs one partial transform
// product plus three atan2 evaluations, and no allocation. Output is
// bit-identical for every thread count. Returns CANCELLED if control.cancelled
// is raised: it is polled while the joint tables are built, while the output
// is allocated (64 MiB steps) and every 2^16 samples, so the stage returns
// within a few tens of milliseconds. INVALID_ARGUMENT for a limb of more than
// kMaxLimbJoints joints. Memory: the output (24 bytes a sample, see
// core/estimate.h) plus 96 bytes per combination of each joint's FDOF
// samples. `space` is owned by the caller and overwritten.
absl::Status ExploreLimb(const Limb& limb, const NeutralPlacement& neutral, FdofGrid grid,
                         const ExploreOptions& options, LimbSpace* space);

// Axis-aligned bounding box of a space's positions (cm).
struct Aabb {
  Vec3 min, max;
};
Aabb BoundingBox(const LimbSpace& space);

}  // namespace gaga

#endif  // GAGA_CORE_EXPLORE_H_
