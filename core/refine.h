// Gait refinement (§12, the dissertation's "Gait Refinement"): after Find
// Path, each FDOF in turn is resampled at a fine resolution while the other
// FDOFs are held at the values they take at the gait's sampled keyframes; the
// space is re-explored and re-organized, and the GA is rerun with the same
// fitness; then the next FDOF.
//
// The refined space of a step for FDOF f is the grid whose FDOF g != f takes
// only the values g has at the four sampled keyframes (RD, RLU and their
// siblings RLD, RU: at most four values each) and whose FDOF f takes the fine
// §4 samples plus its keyframe values. It therefore holds every keyframe with
// f swept finely (and the combinations of those keyframes' values), a space of
// at most 4^(n-1) x (fine samples of f). It is organized with the original
// resolved parameters (duty factor, tolerance, step length) on the original
// box grid (OrganizeParams::grid: the same boxes, slices and front), so the
// current RD-RLU pair and its siblings remain candidates, and the GA reruns
// with the original GA parameters, seed and weights.
//
// Fitness never decreases: a step is kept only when the rerun's best fitness is
// at least the current one (the fitness of an RD-RLU pair does not depend on
// the rest of the space, so the two are comparable); otherwise, or when the
// refined space cannot be organized or searched (empty constrained space, no
// RLU candidates), the step is reported and the current gait stays.
//
// Thread safety: RefineBipedGait may run concurrently on different inputs.
#ifndef GAGA_CORE_REFINE_H_
#define GAGA_CORE_REFINE_H_

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "core/pipeline.h"

namespace gaga {

struct RefineSpec {
  double resolution_deg = 1.0;               // > 0
  double translational_resolution_cm = 1.0;  // > 0, translation-only FDOFs
  // FDOF names to refine in this order; empty: every FDOF in limb order.
  std::vector<std::string> fdofs;
};

struct RefineStepReport {
  std::string fdof;
  int64_t sample_count = 0;       // explored samples of the refined space
  int64_t constrained_count = 0;  // 0 when organize failed
  double fitness_before = 0;
  double refined_fitness = 0;     // the rerun's best; 0 when it could not run
  double fitness_after = 0;       // max(before, refined) in effect: the kept gait's
  bool accepted = false;
  std::string note;               // why a step was not accepted
  double seconds = 0;
};

struct RefineReport {
  double fitness_before = 0;
  double fitness_after = 0;
  std::vector<RefineStepReport> steps;
  double seconds = 0;
};

// Refines the gait `*path` found on `*space` / `*cs` (the outputs of the
// explore, organize and find path stages for `limb`; `organize` the resolved
// parameters `*cs` was built with). When a step is kept, *space, *cs and *path
// are replaced by the refined ones (so the caller animates the refined gait).
// Fails with INVALID_ARGUMENT naming "refine.fdofs[i]" for an unknown FDOF or
// "refine.resolution_deg" for a bad resolution, RESOURCE_EXHAUSTED when a
// refined grid would be too large, and CANCELLED when control.cancelled is
// raised; a failed step of the space itself (organize or find path
// FAILED_PRECONDITION) is reported, not returned. control.on_progress receives
// the fraction of steps done.
absl::Status RefineBipedGait(const Limb& limb, const OrganizeParams& organize, const FindPathSpec& find_path,
                             const RefineSpec& spec, int threads, const StageControl& control, LimbSpace* space,
                             ConstrainedSpace* cs, PathResult* path, RefineReport* report);

}  // namespace gaga

#endif  // GAGA_CORE_REFINE_H_
