// Quadrupedal job benchmark: the whole Find Quad Path job for a
// quadruped from Explore Space to the animation, in-process on 2 threads, with
// the per-stage split. "Cold" runs every stage; "warm" starts from the
// explored, organized and trunk-constrained spaces (what the stage cache
// serves) and runs Find Quad Path and Animate. Also: the fore candidate lists
// of a subsample of hind pairs through the PoseIndex, against a brute-force
// scan over every fore sample, measured in the same run.
#include <chrono>
#include <ctime>
#include <cstdio>
#include <algorithm>
#include <string>
#include <vector>

#include "bench/bench_util.h"
#include "core/pipeline.h"
#include "server/spec/model_io.h"

int main(int argc, char** argv) {
  using namespace gaga;
  const std::string name = argc > 1 ? argv[1] : "apatosaurus";
  const int iterations = argc > 2 ? std::atoi(argv[2]) : 10000;
  // --no-brute: skip the brute-force fore lists (minutes for the dog).
  const bool brute_force = !(argc > 3 && std::string(argv[3]) == "--no-brute");
  const absl::StatusOr<Model> model = bench::LoadQuadrupedOrExit(name);
  QuadSpec spec;
  spec.find_path.ga.iterations = iterations;
  const int threads = 2;
  const double t0 = bench::Now();
  LimbSpace hind, fore;
  ConstrainedSpace hind_cs, fore_cs, hind_tc, fore_tc;
  TrunkSpace trunk;
  const auto check = bench::CheckOrExit;
  check(RunExploreStage(model->hind, spec.sampling, threads, {}, &hind));
  check(RunExploreStage(*model->fore, spec.sampling, threads, {}, &fore));
  const double t1 = bench::Now();
  std::fprintf(stderr, "explored %.2f s\n", t1 - t0);
  check(RunOrganizeStage(model->hind, hind, spec.hind_organize, threads, {}, &hind_cs));
  absl::StatusOr<OrganizeParams> hp = ResolveOrganizeParams(model->hind, spec.sampling, spec.hind_organize);
  check(hp.status());
  check(RunOrganizeStage(*model->fore, fore, ResolveForeOrganizeSpec(spec, *hp), threads, {}, &fore_cs));
  const double t2 = bench::Now();
  std::fprintf(stderr, "organized %.2f s: hind %lld fore %lld\n", t2 - t1, (long long)hind_cs.ConstrainedCount(), (long long)fore_cs.ConstrainedCount());
  check(RunExploreTrunkStage(*model, hind, fore, spec.trunk_sampling, &trunk));
  const double c2 = bench::CpuNow();
  TrunkConstraintStats st;
  check(ApplyTrunkConstraint(hind, hind_cs, fore, fore_cs, trunk, ResolveTrunkMatch(spec, hind_cs, fore_cs), threads,
                             {}, &hind_tc, &fore_tc, &st));
  const double t3 = bench::Now(), c3 = bench::CpuNow();
  std::fprintf(stderr, "trunk %.2f s (hind %lld -> %lld in %.2f s, fore %lld -> %lld in %.2f s)\n", t3 - t2,
               (long long)st.hind_before, (long long)st.hind_after, st.hind_seconds, (long long)st.fore_before,
               (long long)st.fore_after, st.fore_seconds);
  QuadListCache lists;
  absl::StatusOr<QuadPathResult> path =
      RunFindQuadPathStage(hind, hind_tc, fore, fore_tc, trunk, spec, threads, {}, &lists, "bench");
  check(path.status());
  const double t4 = bench::Now(), c4 = bench::CpuNow();
  absl::StatusOr<QuadAnimationResult> anim = RunAnimateQuadStage(*model, hind, hind_tc, fore, fore_tc, trunk, *path, spec);
  check(anim.status());
  const double t5 = bench::Now();
  std::printf("Quadrupedal job: %s, defaults (%.1f deg, population %d x %d iterations, p %.2f), %d threads\n",
              name.c_str(), spec.sampling.angular_resolution_deg, spec.find_path.ga.population, iterations,
              spec.ipsilateral_phase, threads);
  std::printf("  spaces: hind %lld explored, %lld constrained -> %lld after trunk; fore %lld, %lld -> %lld; trunk %d\n",
              static_cast<long long>(hind.size()), static_cast<long long>(st.hind_before),
              static_cast<long long>(st.hind_after), static_cast<long long>(fore.size()),
              static_cast<long long>(st.fore_before), static_cast<long long>(st.fore_after), trunk.size());
  std::printf("  cold: %.3f s total (explore %.3f, organize %.3f, trunk %.3f [hind %.3f, fore %.3f], find quad path "
              "%.3f, animate %.3f)\n",
              t5 - t0, t1 - t0, t2 - t1, t3 - t2, st.hind_seconds, st.fore_seconds, t4 - t3, t5 - t4);
  std::printf("  cpu: trunk %.3f s, find quad path %.3f s (CPU-seconds over both threads)\n", c3 - c2, c4 - c3);
  std::printf("  warm: %.3f s (find quad path + animate); %zu fore lists memoised; fitness %.6g (%d-bit candidates)\n",
              t5 - t3, path->memoised_lists, path->ga.best_fitness, path->bits);
  // A repeat (another seed, as in a study data point) with the first run's fore lists.
  QuadSpec repeat = spec;
  repeat.find_path.ga.seed = spec.find_path.ga.seed + 1;
  const double t6 = bench::Now();
  absl::StatusOr<QuadPathResult> again =
      RunFindQuadPathStage(hind, hind_tc, fore, fore_tc, trunk, repeat, threads, {}, &lists, "bench");
  check(again.status());
  const double t7 = bench::Now();
  std::printf("  repeat with reused lists: %.3f s find quad path (%zu reused, %zu computed; %.2fx the first run)\n",
              t7 - t6, again->reused_lists, again->memoised_lists, (t4 - t3) / (t7 - t6));
  std::printf("  slip: hind %.2f cm, fore %.2f cm; trunk length change %.1f cm, bending dv %.1f ml %.1f deg\n",
              anim->animation.hind.max_stance_slip_cm, anim->animation.fore.max_stance_slip_cm,
              anim->trunk_observables.length_change_cm, anim->trunk_observables.dorsoventral_deg,
              anim->trunk_observables.mediolateral_deg);
  // Fore candidate lists for a subsample of hind pairs: the PoseIndex lists
  // of a fresh problem against a brute-force scan of every fore back sample
  // for every trunk sample (the same rule and choice).
  if (brute_force) {
    QuadProblemParams qp;
    qp.weights = spec.find_path.weights;
    qp.hind_target_height_cm = hind.hip_height_cm;
    qp.fore_target_height_cm = fore.hip_height_cm;
    qp.ipsilateral_phase = spec.ipsilateral_phase;
    qp.match = ResolveTrunkMatch(spec, hind_cs, fore_cs);
    absl::StatusOr<QuadProblem> fresh = QuadProblem::Build(hind, hind_tc, fore, fore_tc, trunk, qp);
    check(fresh.status());
    absl::StatusOr<BipedProblem> fore_problem =
        BipedProblem::Build(fore, fore_tc, qp.weights, qp.fore_target_height_cm);
    check(fore_problem.status());
    Rng rng(7);
    const int n = 20;
    std::vector<BipedProblem::Pair> pairs;
    absl::StatusOr<BipedProblem> hind_problem = BipedProblem::Build(hind, hind_tc, qp.weights, qp.hind_target_height_cm);
    check(hind_problem.status());
    while (static_cast<int>(pairs.size()) < n) {
      const BipedProblem::Pair p = hind_problem->Decode(rng.Next() & ((uint64_t{1} << hind_problem->bits()) - 1));
      if (p.rlu != kNoSample) pairs.push_back(p);
    }
    const double a0 = bench::Now();
    size_t indexed = 0;
    for (const auto& p : pairs) indexed += fresh->ForeRdList(p).size();
    const double a1 = bench::Now();
    size_t brute = 0;
    std::vector<Transform> poses(fore_tc.samples.size());
    for (size_t i = 0; i < poses.size(); ++i) poses[i] = BodyPose(fore, fore_tc, fore_tc.samples[i]);
    for (const auto& p : pairs) {
      const Transform H = HindBodyPoseAt(hind, hind_tc, p, spec.ipsilateral_phase);
      std::vector<uint32_t> list;
      for (const Transform& X_HF : trunk.X_HF) {
        const Transform X = H * X_HF;
        uint32_t best = kNoSample;
        for (uint32_t b : fore_tc.back) {
          if (!TrunkPosesMatch(X, poses[b], qp.match)) continue;
          if (best == kNoSample || fore_problem->SampleError(b) < fore_problem->SampleError(best) ||
              (fore_problem->SampleError(b) == fore_problem->SampleError(best) && b < best))
            best = b;
        }
        if (best != kNoSample) list.push_back(best);
      }
      std::sort(list.begin(), list.end());
      list.erase(std::unique(list.begin(), list.end()), list.end());
      brute += list.size();
    }
    const double a2 = bench::Now();
    std::printf("  fore RD lists, %d hind pairs: indexed %.4f s (%.2f ms/list), brute force %.3f s (%.1f ms/list): "
                "%.0fx; list entries %zu vs %zu%s\n",
                n, a1 - a0, 1e3 * (a1 - a0) / n, a2 - a1, 1e3 * (a2 - a1) / n, (a2 - a1) / (a1 - a0), indexed, brute,
                indexed == brute ? " (equal)" : " (DIFFER)");
  }
  return 0;
}
