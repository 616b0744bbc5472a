#include "core/pipeline.h"

namespace gaga {

double StepLengthCm(const OrganizeSpec& spec, const Limb& limb, double hip_height_cm) {
  if (spec.step_length_cm) return *spec.step_length_cm;
  return spec.step_length_hip_heights.value_or(limb.default_step_length_hip_heights) * hip_height_cm;
}

absl::Status RunExploreStage(const Limb& limb, const SamplingParams& sampling, int threads,
                             const StageControl& control, LimbSpace* out) {
  absl::StatusOr<NeutralPlacement> neutral = ComputeNeutralPlacement(limb);
  if (!neutral.ok()) return neutral.status();
  absl::StatusOr<FdofGrid> grid = BuildFdofGrid(limb, sampling);
  if (!grid.ok()) return grid.status();
  if (absl::Status s = ExploreLimb(limb, *neutral, *std::move(grid), {threads, control}, out); !s.ok()) return s;
  out->sampling = sampling;
  return absl::OkStatus();
}

absl::StatusOr<OrganizeParams> ResolveOrganizeParams(const Limb& limb, const SamplingParams& sampling,
                                                     const OrganizeSpec& spec) {
  absl::StatusOr<NeutralPlacement> neutral = ComputeNeutralPlacement(limb);
  if (!neutral.ok()) return neutral.status();
  OrganizeParams p;
  p.duty_factor = spec.duty_factor;
  p.tolerance_deg = spec.tolerance_deg.value_or(sampling.angular_resolution_deg);
  p.step_length_cm = StepLengthCm(spec, limb, neutral->hip_height_cm);
  p.step_width_cm = spec.step_width_cm.value_or(-1.0);
  p.box_count = spec.box_count;
  return p;
}

absl::Status RunOrganizeStage(const Limb& limb, const LimbSpace& space, const OrganizeSpec& spec, int threads,
                              const StageControl& control, ConstrainedSpace* out) {
  absl::StatusOr<OrganizeParams> p = ResolveOrganizeParams(limb, space.sampling, spec);
  if (!p.ok()) return p.status();
  p->threads = threads;
  p->control = control;
  return OrganizeSpace(space, *p, out);
}

absl::StatusOr<PathResult> RunFindPathStage(const LimbSpace& space, const ConstrainedSpace& cs,
                                            const FindPathSpec& spec, const StageControl& control) {
  absl::StatusOr<BipedProblem> problem =
      BipedProblem::Build(space, cs, spec.weights, spec.target_height_cm.value_or(space.hip_height_cm));
  if (!problem.ok()) return problem.status();
  absl::StatusOr<GaResult> ga = RunGa(*problem, spec.ga, control);
  if (!ga.ok()) return ga.status();
  PathResult r;
  r.ga = *std::move(ga);
  r.pair = problem->Decode(r.ga.best);
  r.terms = problem->Terms(r.pair);
  r.bits_rd = problem->bits_rd();
  r.bits_rlu = problem->bits_rlu();
  if (r.pair.rlu == kNoSample || !(r.ga.best_fitness > 0)) {
    return absl::FailedPreconditionError(
        "find path: no candidate with a non-empty RLU slice was found; change organize.duty_factor or "
        "organize.step_length, or raise ga.iterations");
  }
  return r;
}

absl::StatusOr<AnimationResult> RunAnimateStage(const Limb& limb, const LimbSpace& space, const ConstrainedSpace& cs,
                                                const PathResult& path, const AnimateSpec& spec) {
  AnimateParams p;
  p.frames_per_cycle = spec.frames_per_cycle;
  p.step_height_cm = spec.step_height_hip_heights * space.hip_height_cm;
  absl::StatusOr<GaitAnimation> anim = AnimateBipedGait(limb, space, cs, path.pair, p);
  if (!anim.ok()) return anim.status();
  AnimationResult r;
  r.observables = ComputeObservables(limb, *anim);
  r.animation = *std::move(anim);
  return r;
}

}  // namespace gaga
