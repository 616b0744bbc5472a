// A downsampled view of an explored LROM space and its constrained subset for
// viewers (the dashboard's space viewer, GET /v1/jobs/{id}/space): which
// samples to draw, where they are, whether the constraints kept them, and the
// per-box minimum RMS orientation change the dissertation colours boxes by.
//
// Units: positions in cm in the box-grid frame (world axes §1, x lateral with
// the organize step-width shift applied, y up, z forward); angles in degrees.
// RMS orientation change of a sample from neutral: sqrt((p^2 + y^2 + r^2) / 3).
//
// Thread safety: pure functions; inputs are read only.
#ifndef GAGA_CORE_SPACE_VIEW_H_
#define GAGA_CORE_SPACE_VIEW_H_

#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "core/explore.h"
#include "core/organize.h"

namespace gaga {

inline constexpr int64_t kDefaultSpaceViewLimit = 20000;
inline constexpr int64_t kMaxSpaceViewLimit = 200000;

// One non-empty box of the organize grid.
struct SpaceViewBox {
  int ix = 0, iy = 0, iz = 0;
  int64_t explored_count = 0;   // explored samples in the box
  int64_t kept_count = 0;       // of which constrained (kept)
  double min_rms_deg = 0;       // smallest RMS orientation change among the explored samples
  double kept_min_rms_deg = 0;  // among the kept samples (0 when kept_count == 0)
};

struct SpaceView {
  int64_t explored_count = 0;     // samples in the explored space
  int64_t constrained_count = 0;  // kept by the constraints (0 without a constrained space)
  bool has_constrained = false;   // a constrained space was given
  // The drawn samples, ascending explored index (parallel arrays).
  std::vector<uint32_t> samples;   // explored sample index
  std::vector<float> positions_cm; // (k x 3)
  std::vector<float> angles_deg;   // (k x 3) pitch, yaw, roll from neutral
  std::vector<uint8_t> kept;       // (k) 1 if in the constrained space
  std::vector<int32_t> box;        // (k) index into boxes, -1 without a grid
  int64_t kept_shown = 0, pruned_shown = 0;
  // The grid (only with a constrained space) and its non-empty boxes, in box
  // index order ((iz * ny + iy) * nx + ix).
  BoxGrid grid;
  std::vector<SpaceViewBox> boxes;
};

// Picks at most `limit` samples in [1, kMaxSpaceViewLimit] (INVALID_ARGUMENT
// otherwise): every sample when the space is that small; else kept and pruned
// samples each drawn uniformly at random by a fixed hash of the sample index
// (deterministic, no aliasing with the sampling grid), the kept ones given at
// least half the budget (all of them if they fit) so that a small constrained
// space stays visible. `cs` may be null (explored space only); when given it
// must have been organized from `space` (FAILED_PRECONDITION otherwise).
absl::StatusOr<SpaceView> MakeSpaceView(const LimbSpace& space, const ConstrainedSpace* cs, int64_t limit);

}  // namespace gaga

#endif  // GAGA_CORE_SPACE_VIEW_H_
