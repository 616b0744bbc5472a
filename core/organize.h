// Organize Space: the LROM space (boxes, §5) and the bipedal dual-support +
// bilateral-symmetry constraint (§6-§7), with the back and slice data the GA
// indexes (§8).
#ifndef GAGA_CORE_ORGANIZE_H_
#define GAGA_CORE_ORGANIZE_H_

#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "core/explore.h"
#include "core/math.h"
#include "core/param_range.h"

namespace gaga {

inline constexpr uint32_t kNoSample = std::numeric_limits<uint32_t>::max();

// Gait timing (§6) in world units.
struct GaitTiming {
  double duty_factor = 0.6;  // beta in (0.5, 1)
  double step_length_cm = 0; // L: body travel during one limb's stance
  double stride_cm = 0;      // S = L / beta
  double dual_support_cm = 0;  // D = L - S / 2
  double swing_cm = 0;       // L - D = S / 2, RD -> RLD

  static GaitTiming Make(double duty_factor, double step_length_cm);
};

struct BoxGrid;

// The most boxes a box grid may have (OrganizeSpace fails with
// FAILED_PRECONDITION naming organize.box_count beyond it): the per-box
// tables take about 100 bytes a box and thread.
inline constexpr int64_t kMaxBoxes = int64_t{1} << 24;

// The range of one Organize parameter, stated once: OrganizeSpace checks its
// parameters against it, and the job spec's validation maps it onto the
// spec's fields (server/spec/job_spec.cc). `name` is the parameter's name in
// OrganizeParams and in the spec's organize messages.
using OrganizeRange = ParamRange;  // core/param_range.h
inline constexpr OrganizeRange kOrganizeDutyFactor{"duty_factor", 0.5, 1.0, false, false, " for a walk"};
inline constexpr OrganizeRange kOrganizeToleranceDeg{"tolerance_deg", 0, 45, false, true};
inline constexpr OrganizeRange kOrganizeBoxCount{"box_count", 2, 1000, true, true};

// The defaults a job's organize parameters take when the spec leaves them out.
inline constexpr double kDefaultDutyFactor = 0.6;
inline constexpr int kDefaultBoxCount = 50;

struct OrganizeParams {
  double duty_factor = kDefaultDutyFactor;  // kOrganizeDutyFactor
  // epsilon: max RMS orientation offset of a sibling (kOrganizeToleranceDeg).
  // The product default is the space's angular resolution, which
  // ResolveOrganizeParams (core/pipeline.h) fills in; a bare OrganizeParams
  // starts from the default angular resolution.
  double tolerance_deg = SamplingParams{}.angular_resolution_deg;
  double step_length_cm = 0;         // L, > 0 (callers convert hip-height multiples)
  // Lateral distance between the left and right prints, cm; < 0 keeps the
  // neutral stance width (2 |x_foot| at neutral). Changing it shifts the cloud
  // laterally against the sagittal plane x = 0.
  double step_width_cm = -1;
  int box_count = kDefaultBoxCount;  // B boxes along the travel axis z (kOrganizeBoxCount)
  int threads = 0;                   // 0 = hardware concurrency
  StageControl control;
  // Optional (not owned; not part of the cache key, so never used for cached
  // stages): organize on this box grid (corner, box size, counts, lateral
  // shift) instead of the one the space's bounding box gives; box_count and
  // step_width_cm are then ignored and samples outside the grid fall into its
  // edge boxes. Refinement (core/refine.h) re-organizes a refined space on the
  // original grid, so the original pairs keep their boxes and the front.
  const BoxGrid* grid = nullptr;
};

// The box grid of a space (§5): cubic boxes of side box_cm from min_cm.
struct BoxGrid {
  Vec3 min_cm;        // AABB minimum (after the lateral shift)
  Vec3 max_cm;        // AABB maximum
  double box_cm = 0;  // (max.z - min.z) / B
  int nx = 0, ny = 0, nz = 0;
  double shift_x_cm = 0;  // lateral shift applied to every sample (step width)

  int BoxCount() const { return nx * ny * nz; }
  int Index(int ix, int iy, int iz) const { return (iz * ny + iy) * nx + ix; }
  // Box coordinate along an axis, clamped into the grid.
  int Coord(int axis, double v) const;
};

// The organized, constrained space. Indices refer to samples of the explored
// LimbSpace the space was built from.
struct ConstrainedSpace {
  BoxGrid grid;
  GaitTiming timing;
  double tolerance_rad = 0;
  int swing_boxes = 0;         // round((L - D) / box): RD -> sibling
  int dual_support_slices = 0; // round(D / box): RD slice -> RLU slice
  int64_t explored_count = 0;

  // Constrained samples (those with a sibling), ascending sample index, and
  // the sibling of each (parallel arrays).
  std::vector<uint32_t> samples;   // (m) explored sample index
  std::vector<uint32_t> siblings;  // (m) explored sample index of the sibling
  std::vector<float> sibling_rms_rad;  // (m) RMS offset to the sibling, rad

  // Back data: positions into `samples` of those at least L behind the front.
  std::vector<uint32_t> back;      // (n_back) index into samples
  // Slice data: positions into `samples` grouped by forward box iz (CSR).
  std::vector<uint32_t> slice_start;  // (nz + 1)
  std::vector<uint32_t> slice_items;  // (m) index into samples, grouped by slice
  // Visual summary per box: smallest RMS orientation change from neutral among
  // the explored samples in the box, rad (NaN for an empty box).
  std::vector<float> box_min_rms_rad;  // (nx * ny * nz)

  int64_t ConstrainedCount() const { return static_cast<int64_t>(samples.size()); }
  int64_t MaxSliceCount() const;
  int SliceOf(const LimbSpace& space, uint32_t sample) const;
};

// Builds the box grid, finds every sample's sibling (§7) and the back and slice
// data. Two passes over the space bucket the samples by box (only boxes that
// some sample's target box is, and only queries whose mirrored orientation
// lies within sqrt(3) * epsilon of that box's orientation range); each target
// box then indexes its samples by an orientation grid, and queries grouped by
// grid cell scan only the cells within sqrt(3) * epsilon, with the exact
// double-precision rule (nearest MirroredRmsOffset below epsilon, ties: the
// lower sample index) applied to the candidates near the float minimum, so the
// result is the exhaustive search's. Deterministic for any thread count (the
// result does not depend on the order of the search). Uses `threads` threads
// and scratch of 16 bytes per sample whose target box holds samples plus 16
// per sample in such a target box, mapped in one go (huge pages where the
// kernel offers them); the space is only read. Fails with:
//   INVALID_ARGUMENT naming organize.* for out-of-range parameters;
//   FAILED_PRECONDITION naming the parameter to change when the constrained
//   space, the back data or the RLU slices are empty;
//   CANCELLED when control.cancelled is raised.
absl::Status OrganizeSpace(const LimbSpace& space, const OrganizeParams& params, ConstrainedSpace* out);

// The RMS angular offset of §7 between sample a and the mirror image of b:
// sqrt(((pa - pb)^2 + (ya + yb)^2 + (ra + rb)^2) / 3), radians.
double MirroredRmsOffset(const float* angles_a, const float* angles_b);

}  // namespace gaga

#endif  // GAGA_CORE_ORGANIZE_H_
