// A quadrupedal job's Find Quad Path inputs at a spec, for the benchmarks
// (header only): both pairs explored and organized, the trunk explored and
// the trunk constraint applied, as the job runner does it (no cache).
#ifndef GAGA_BENCH_QUAD_SPACES_H_
#define GAGA_BENCH_QUAD_SPACES_H_

#include "absl/status/status.h"
#include "core/pipeline.h"
#include "core/trunk.h"

namespace gaga::bench {

struct QuadSpaces {
  LimbSpace hind, fore;
  ConstrainedSpace hind_cs, fore_cs;  // organized
  ConstrainedSpace hind_tc, fore_tc;  // trunk-constrained: Find Quad Path's spaces
  TrunkSpace trunk;
};

// The spaces of `model` at `spec` on `threads` threads; an organize or trunk
// failure (no gait at the spec) is returned as is.
inline absl::Status BuildQuadSpaces(const Model& model, const QuadSpec& spec, int threads, QuadSpaces* q) {
  if (absl::Status s = RunExploreStage(model.hind, spec.sampling, threads, {}, &q->hind); !s.ok()) return s;
  if (absl::Status s = RunExploreStage(*model.fore, spec.sampling, threads, {}, &q->fore); !s.ok()) return s;
  if (absl::Status s = RunOrganizeStage(model.hind, q->hind, spec.hind_organize, threads, {}, &q->hind_cs); !s.ok()) {
    return s;
  }
  absl::StatusOr<OrganizeParams> hp = ResolveOrganizeParams(model.hind, spec.sampling, spec.hind_organize);
  if (!hp.ok()) return hp.status();
  if (absl::Status s = RunOrganizeStage(*model.fore, q->fore, ResolveForeOrganizeSpec(spec, *hp), threads, {},
                                        &q->fore_cs);
      !s.ok()) {
    return s;
  }
  if (absl::Status s = RunExploreTrunkStage(model, q->hind, q->fore, spec.trunk_sampling, &q->trunk); !s.ok()) return s;
  return ApplyTrunkConstraint(q->hind, q->hind_cs, q->fore, q->fore_cs, q->trunk,
                              ResolveTrunkMatch(spec, q->hind_cs, q->fore_cs), threads, {}, &q->hind_tc, &q->fore_tc,
                              nullptr);
}

// The Find Quad Path problem's parameters for these spaces, as
// RunFindQuadPathStage sets them.
inline QuadProblemParams QuadParamsFor(const QuadSpaces& q, const QuadSpec& spec, int threads) {
  QuadProblemParams p;
  p.weights = spec.find_path.weights;
  p.hind_target_height_cm = spec.find_path.target_height_cm.value_or(q.hind.hip_height_cm);
  p.fore_target_height_cm = spec.fore_target_height_cm.value_or(q.fore.hip_height_cm);
  p.ipsilateral_phase = spec.ipsilateral_phase;
  p.pose_grid = spec.pose_grid;
  p.match = ResolveTrunkMatch(spec, q.hind_tc, q.fore_tc);
  p.threads = threads;
  return p;
}

}  // namespace gaga::bench

#endif  // GAGA_BENCH_QUAD_SPACES_H_
