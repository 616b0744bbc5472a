#include "core/pipeline.h"

#include <algorithm>
#include <chrono>

#include "absl/strings/str_cat.h"
#include "core/exact.h"
#include "core/exact_quad.h"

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
  PathResult r;
  if (spec.optimizer == Optimizer::kExact || spec.report_optimum) {
    const auto t0 = std::chrono::steady_clock::now();
    absl::StatusOr<BipedOptimum> opt = SolveBipedExact(*problem, control);
    if (!opt.ok()) return opt.status();
    r.optimum.computed = opt->found;
    r.optimum.fitness = opt->fitness;
    r.optimum.pairs = opt->pairs;
    r.optimum.pairs_scored = opt->pairs_scored;
    r.optimum.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (spec.optimizer == Optimizer::kExact) {
      r.ga.best = opt->candidate;
      r.ga.best_fitness = opt->fitness;
      r.ga.evaluations = r.ga.fitness_computed = opt->pairs_scored;
      r.ga.stop = SearchStop::kExact;
    }
  }
  if (spec.optimizer == Optimizer::kGa) {
    absl::StatusOr<GaResult> ga = RunGa(*problem, spec.ga, control);
    if (!ga.ok()) return ga.status();
    r.ga = *std::move(ga);
  }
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

absl::StatusOr<OptimumReport> QuadFitnessBound(const LimbSpace& hind, const ConstrainedSpace& hind_cs,
                                               const LimbSpace& fore, const ConstrainedSpace& fore_cs,
                                               const QuadSpec& spec, const StageControl& control) {
  const auto t0 = std::chrono::steady_clock::now();
  OptimumReport r;
  r.bound = true;
  double error = 0;
  const double heights[2] = {spec.find_path.target_height_cm.value_or(hind.hip_height_cm),
                             spec.fore_target_height_cm.value_or(fore.hip_height_cm)};
  const LimbSpace* spaces[2] = {&hind, &fore};
  const ConstrainedSpace* css[2] = {&hind_cs, &fore_cs};
  for (int k = 0; k < 2; ++k) {
    absl::StatusOr<BipedProblem> problem = BipedProblem::Build(*spaces[k], *css[k], spec.find_path.weights, heights[k]);
    if (!problem.ok()) return problem.status();
    absl::StatusOr<BipedOptimum> opt = SolveBipedExact(*problem, control);
    if (!opt.ok()) return opt.status();
    r.pairs += opt->pairs;
    r.pairs_scored += opt->pairs_scored;
    if (!opt->found) return r;  // no pair: no quadrupedal candidate either (computed stays false)
    error += opt->error;
  }
  r.computed = true;
  r.fitness = 1.0 / (1.0 + error * (1 - 1e-5));
  r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return r;
}

absl::StatusOr<AnimationResult> RunAnimateStage(const Limb& limb, const LimbSpace& space, const ConstrainedSpace& cs,
                                                const PathResult& path, const AnimateSpec& spec,
                                                const StageControl& control) {
  AnimateParams p;
  p.control = control;
  p.frames_per_cycle = spec.frames_per_cycle;
  p.step_height_cm = spec.step_height_hip_heights * space.hip_height_cm;
  absl::StatusOr<GaitAnimation> anim = AnimateBipedGait(limb, space, cs, path.pair, p);
  if (!anim.ok()) return anim.status();
  AnimationResult r;
  r.observables = ComputeObservables(limb, *anim);
  r.animation = *std::move(anim);
  return r;
}

OrganizeSpec ResolveForeOrganizeSpec(const QuadSpec& spec, const OrganizeParams& hind) {
  OrganizeSpec fore = spec.fore_organize;
  if (!fore.step_length_cm && !fore.step_length_hip_heights) {
    fore.step_length_cm = hind.step_length_cm / hind.duty_factor * fore.duty_factor;
  }
  return fore;
}

TrunkMatch ResolveTrunkMatch(const QuadSpec& spec, const ConstrainedSpace& hind_cs, const ConstrainedSpace& fore_cs) {
  TrunkMatch m;
  m.tolerance_rad = spec.trunk_tolerance_deg.value_or(spec.sampling.angular_resolution_deg) * kDegToRad;
  m.box_cm = spec.trunk_box_cm.value_or(std::max(hind_cs.grid.box_cm, fore_cs.grid.box_cm));
  return m;
}

absl::Status RunExploreTrunkStage(const Model& model, const LimbSpace& hind, const LimbSpace& fore,
                                  const TrunkSamplingParams& params, TrunkSpace* out, const StageControl& control) {
  if (!model.trunk) {
    return absl::FailedPreconditionError(absl::StrCat("model: ", model.name, " has no trunk (not a quadruped)"));
  }
  return ExploreTrunk(*model.trunk, hind.hip_height_cm, fore.hip_height_cm, params, out, control);
}

absl::StatusOr<QuadPathResult> RunFindQuadPathStage(const LimbSpace& hind, const ConstrainedSpace& hind_cs,
                                                    const LimbSpace& fore, const ConstrainedSpace& fore_cs,
                                                    const TrunkSpace& trunk, const QuadSpec& spec, int threads,
                                                    const StageControl& control, QuadListCache* list_cache,
                                                    const std::string& list_key) {
  const QuadProblemParams p = QuadProblemParamsFor(hind, hind_cs, fore, fore_cs, spec, threads, control);
  absl::StatusOr<QuadProblem> problem = QuadProblem::Build(hind, hind_cs, fore, fore_cs, trunk, p);
  if (!problem.ok()) return problem.status();
  if (list_cache) {
    // A snapshot of another shape (a key collision) is simply not used.
    if (auto lists = list_cache->Get(list_key)) (void)problem->ImportLists(*lists);
  }
  absl::StatusOr<QuadPathResult> r = FindQuadPath(*problem, spec.find_path.ga, control);
  if (list_cache && r.ok() && r->memoised_lists > 0) list_cache->Put(list_key, problem->ExportLists());
  return r;
}

absl::StatusOr<QuadAnimationResult> RunAnimateQuadStage(const Model& model, const LimbSpace& hind,
                                                        const ConstrainedSpace& hind_cs, const LimbSpace& fore,
                                                        const ConstrainedSpace& fore_cs, const TrunkSpace& trunk,
                                                        const QuadPathResult& path, const QuadSpec& spec,
                                                        const StageControl& control) {
  if (!model.fore || !model.trunk) return absl::FailedPreconditionError("model: not a quadruped");
  AnimateParams hp, fp;
  hp.control = fp.control = control;
  hp.frames_per_cycle = fp.frames_per_cycle = spec.animate.frames_per_cycle;
  hp.step_height_cm = spec.animate.step_height_hip_heights * hind.hip_height_cm;
  fp.step_height_cm = spec.animate.step_height_hip_heights * fore.hip_height_cm;
  absl::StatusOr<QuadAnimation> a = AnimateQuadGait(model.hind, hind, hind_cs, *model.fore, fore, fore_cs, *model.trunk,
                                                    trunk, path.best, spec.ipsilateral_phase, hp, fp);
  if (!a.ok()) return a.status();
  QuadAnimationResult r;
  r.hind_observables = ComputeObservables(model.hind, a->hind);
  r.fore_observables = ComputeObservables(*model.fore, a->fore);
  r.trunk_observables = ComputeTrunkObservables(*a);
  if (path.best.fore.rd != kNoSample && path.best.fore.rlu != kNoSample) {
    r.trunk_joins = MeasureTrunkJoins(hind, hind_cs, fore, fore_cs, trunk, ResolveTrunkMatch(spec, hind_cs, fore_cs),
                                      path.best, spec.ipsilateral_phase);
  }
  r.animation = *std::move(a);
  return r;
}

}  // namespace gaga
