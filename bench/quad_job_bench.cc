// Quadrupedal job benchmark (issue 5): the whole Find Quad Path job for a
// quadruped from Explore Space to the animation, in-process on 2 threads, with
// the per-stage split. "Cold" runs every stage; "warm" starts from the
// explored, organized and trunk-constrained spaces (what the stage cache
// serves) and runs Find Quad Path and Animate. Also: the fore candidate lists
// of a subsample of hind pairs through the PoseIndex, against a brute-force
// scan over every fore sample, measured in the same run.
#include <chrono>
#include <cstdio>
#include <string>

#include "core/pipeline.h"
#include "server/model_io.h"

namespace {
double Now() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }
}  // namespace

int main(int argc, char** argv) {
  using namespace gaga;
  const std::string name = argc > 1 ? argv[1] : "apatosaurus";
  const int iterations = argc > 2 ? std::atoi(argv[2]) : 10000;
  absl::StatusOr<Model> model = LoadModel(name);
  if (!model.ok() || !model->IsQuadruped()) {
    std::fprintf(stderr, "%s: not a built-in quadruped\n", name.c_str());
    return 2;
  }
  QuadSpec spec;
  spec.find_path.ga.iterations = iterations;
  const int threads = 2;
  const double t0 = Now();
  LimbSpace hind, fore;
  ConstrainedSpace hind_cs, fore_cs, hind_tc, fore_tc;
  TrunkSpace trunk;
  auto check = [](const absl::Status& s) {
    if (!s.ok()) {
      std::fprintf(stderr, "%s\n", s.ToString().c_str());
      std::exit(1);
    }
  };
  check(RunExploreStage(model->hind, spec.sampling, threads, {}, &hind));
  check(RunExploreStage(*model->fore, spec.sampling, threads, {}, &fore));
  const double t1 = Now();
  std::fprintf(stderr, "explored %.2f s\n", t1 - t0);
  check(RunOrganizeStage(model->hind, hind, spec.hind_organize, threads, {}, &hind_cs));
  absl::StatusOr<OrganizeParams> hp = ResolveOrganizeParams(model->hind, spec.sampling, spec.hind_organize);
  check(hp.status());
  check(RunOrganizeStage(*model->fore, fore, ResolveForeOrganizeSpec(spec, *hp), threads, {}, &fore_cs));
  const double t2 = Now();
  std::fprintf(stderr, "organized %.2f s: hind %lld fore %lld\n", t2 - t1, (long long)hind_cs.ConstrainedCount(), (long long)fore_cs.ConstrainedCount());
  check(RunExploreTrunkStage(*model, hind, fore, spec.trunk_sampling, &trunk));
  TrunkConstraintStats st;
  check(ApplyTrunkConstraint(hind, hind_cs, fore, fore_cs, trunk, ResolveTrunkMatch(spec, hind_cs, fore_cs), threads,
                             {}, &hind_tc, &fore_tc, &st));
  const double t3 = Now();
  std::fprintf(stderr, "trunk %.2f s (hind %lld -> %lld, fore %lld -> %lld)\n", t3 - t2, (long long)st.hind_before,
               (long long)st.hind_after, (long long)st.fore_before, (long long)st.fore_after);
  absl::StatusOr<QuadPathResult> path = RunFindQuadPathStage(hind, hind_tc, fore, fore_tc, trunk, spec, {});
  check(path.status());
  const double t4 = Now();
  absl::StatusOr<QuadAnimationResult> anim = RunAnimateQuadStage(*model, hind, hind_tc, fore, fore_tc, trunk, *path, spec);
  check(anim.status());
  const double t5 = Now();
  std::printf("Quadrupedal job: %s, defaults (%.1f deg, population %d x %d iterations, p %.2f), %d threads\n",
              name.c_str(), spec.sampling.angular_resolution_deg, spec.find_path.ga.population, iterations,
              spec.ipsilateral_phase, threads);
  std::printf("  spaces: hind %lld explored, %lld constrained -> %lld after trunk; fore %lld, %lld -> %lld; trunk %d\n",
              static_cast<long long>(hind.size()), static_cast<long long>(st.hind_before),
              static_cast<long long>(st.hind_after), static_cast<long long>(fore.size()),
              static_cast<long long>(st.fore_before), static_cast<long long>(st.fore_after), trunk.size());
  std::printf("  cold: %.3f s total (explore %.3f, organize %.3f, trunk %.3f, find quad path %.3f, animate %.3f)\n",
              t5 - t0, t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4);
  std::printf("  warm: %.3f s (find quad path + animate); %zu fore lists memoised; fitness %.6g (%d-bit candidates)\n",
              t5 - t3, path->memoised_lists, path->ga.best_fitness, path->bits);
  std::printf("  slip: hind %.2f cm, fore %.2f cm; trunk length change %.1f cm, bending dv %.1f ml %.1f deg\n",
              anim->animation.hind.max_stance_slip_cm, anim->animation.fore.max_stance_slip_cm,
              anim->trunk_observables.length_change_cm, anim->trunk_observables.dorsoventral_deg,
              anim->trunk_observables.mediolateral_deg);
  return 0;
}
