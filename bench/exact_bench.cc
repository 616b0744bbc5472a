// Exact Find Path benchmark: time to the exact bipedal optimum (core/exact.h,
// branch and bound) against one GA run at the defaults (population 1000 x
// 10,000 iterations) and against the brute force over every RD-RLU pair, on
// the same problem in the same run, 1 thread each. The three agree or it
// exits 1 (the GA may only fall short).
//
// Usage: exact_bench [model [hind|fore]] (default: tyrannosaurus hind).
//
// exact_bench quad model [max_hind_pairs]: the quadrupedal job at the
// defaults (2 threads): the exact optimum of Find Quad Path (core/exact_quad.h,
// on a fresh problem, so its fore lists are its own cost) against one GA run
// (a fresh problem too) and the proven bound of the two bipedal optima
// (QuadFitnessBound). Exits 1 if the GA beats a complete exact search or the
// exact search beats the bound.
#include <algorithm>
#include <bit>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "bench/bench_util.h"
#include "bench/quad_spaces.h"
#include "core/exact.h"
#include "core/exact_quad.h"
#include "core/pipeline.h"

namespace {

using namespace gaga;

int QuadBench(const std::string& name, int64_t max_hind_pairs) {
  const int threads = 2;
  absl::StatusOr<Model> model = bench::LoadQuadrupedOrExit(name);
  QuadSpec spec;
  bench::QuadSpaces q;
  const double t_spaces0 = bench::Now();
  bench::CheckOrExit(bench::BuildQuadSpaces(*model, spec, threads, &q));
  const double t_spaces = bench::Now() - t_spaces0;
  const QuadProblemParams params = bench::QuadParamsFor(q, spec, threads);
  absl::StatusOr<QuadProblem> problem = QuadProblem::Build(q.hind, q.hind_tc, q.fore, q.fore_tc, q.trunk, params);
  bench::CheckOrExit(problem.status());
  QuadExactParams ep;
  ep.max_hind_pairs = max_hind_pairs;
  const double t0 = bench::Now();
  absl::StatusOr<QuadOptimum> opt = SolveQuadExact(*problem, q.hind, q.hind_tc, q.fore, q.fore_tc, params, ep);
  const double t_exact = bench::Now() - t0;
  bench::CheckOrExit(opt.status());
  const double t1 = bench::Now();
  absl::StatusOr<QuadPathResult> ga = RunFindQuadPathStage(q.hind, q.hind_tc, q.fore, q.fore_tc, q.trunk, spec, threads, {});
  const double t_ga = bench::Now() - t1;
  bench::CheckOrExit(ga.status());
  absl::StatusOr<OptimumReport> bound = QuadFitnessBound(q.hind, q.hind_tc, q.fore, q.fore_tc, spec);
  bench::CheckOrExit(bound.status());
  std::printf("Exact Find Quad Path: %s, default spec (%d-bit candidates, %lld hind pairs), %d threads; spaces %.1f s\n",
              name.c_str(), problem->bits(), static_cast<long long>(opt->hind_pairs), threads, t_spaces);
  std::printf("  exact:      %.3f s, %s; %lld hind pairs visited (%.3g%%), %lld fore pairs scored, %zu fore lists; "
              "best %.9g (hind error %.6g + fore %.6g, fore floor %.6g), bound %.9g\n",
              t_exact, opt->complete ? "complete (the optimum)" : "stopped at the limit (a bound)",
              static_cast<long long>(opt->hind_pairs_visited),
              100.0 * static_cast<double>(opt->hind_pairs_visited) / static_cast<double>(std::max<int64_t>(1, opt->hind_pairs)),
              static_cast<long long>(opt->fore_pairs_scored), opt->lists, opt->fitness, opt->hind_error, opt->fore_error,
              opt->fore_floor, opt->bound_fitness);
  std::printf("  one GA run: %.3f s, %zu fore lists; best %.9g (gap to the exact %s %.3g%%)\n", t_ga, ga->memoised_lists,
              ga->ga.best_fitness, opt->complete ? "optimum" : "bound",
              100 * (opt->bound_fitness - ga->ga.best_fitness) / opt->bound_fitness);
  std::printf("  bipedal bound (QuadFitnessBound): %.9g, %.3f s; exact / GA time %.2fx\n", bound->fitness, bound->seconds,
              t_exact / t_ga);
  if ((opt->complete && ga->ga.best_fitness > opt->fitness) || opt->bound_fitness > bound->fitness ||
      (opt->found && opt->fitness > opt->bound_fitness)) {
    std::fprintf(stderr, "exact_bench: the exact quad optimum disagrees with the GA or the bound\n");
    return 1;
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc > 2 && std::string(argv[1]) == "quad") {
    return QuadBench(argv[2], argc > 3 ? std::atoll(argv[3]) : 0);
  }
  const std::string name = argc > 1 ? argv[1] : "tyrannosaurus";
  const LimbKind kind = argc > 2 && std::string(argv[2]) == "fore" ? LimbKind::kFore : LimbKind::kHind;
  absl::StatusOr<Model> model = LoadModel(name);
  if (!model.ok()) return 2;
  absl::StatusOr<const Limb*> limb = model->GetLimb(kind);
  if (!limb.ok()) return 2;
  BipedSpec spec;
  LimbSpace space;
  ConstrainedSpace cs;
  bench::CheckOrExit(RunExploreStage(**limb, spec.sampling, 2, {}, &space));
  bench::CheckOrExit(RunOrganizeStage(**limb, space, spec.organize, 2, {}, &cs));
  absl::StatusOr<BipedProblem> problem = BipedProblem::Build(space, cs, spec.find_path.weights, space.hip_height_cm);
  bench::CheckOrExit(problem.status());
  // Exact: the best of 5 solves.
  double t_exact = 1e300;
  BipedOptimum opt;
  for (int r = 0; r < 5; ++r) {
    const double t0 = bench::Now();
    absl::StatusOr<BipedOptimum> o = SolveBipedExact(*problem);
    t_exact = std::min(t_exact, bench::Now() - t0);
    bench::CheckOrExit(o.status());
    opt = *o;
  }
  // The brute force only up to 2e9 pairs (about 30 s).
  const bool do_brute = opt.pairs <= 2000000000;
  const double t1 = bench::Now();
  const BipedOptimum brute = do_brute ? SolveBipedBruteForce(*problem) : opt;
  const double t_brute = do_brute ? bench::Now() - t1 : 0.0;
  const double t2 = bench::Now();
  absl::StatusOr<GaResult> ga = RunGa(*problem, spec.find_path.ga);
  const double t_ga = bench::Now() - t2;
  bench::CheckOrExit(ga.status());
  std::printf("Exact Find Path: %s %s, default spec (%d-bit candidates, %lld RD-RLU pairs), 1 thread\n", name.c_str(),
              std::string(LimbKindName(kind)).c_str(), problem->bits(), static_cast<long long>(opt.pairs));
  std::printf("  branch and bound: %.4f s (best of 5), %lld pairs scored (%.3g%%), %lld RDs entered; optimum %.9g\n",
              t_exact, static_cast<long long>(opt.pairs_scored), 100.0 * static_cast<double>(opt.pairs_scored) / static_cast<double>(opt.pairs),
              static_cast<long long>(opt.rds_visited), opt.fitness);
  if (do_brute) {
    std::printf("  brute force:      %.4f s, %.3e pairs/s; optimum %.9g\n", t_brute,
                static_cast<double>(brute.pairs) / t_brute, brute.fitness);
  } else {
    std::printf("  brute force:      skipped (over 2e9 pairs)\n");
  }
  std::printf("  one GA run:       %.4f s, %.3e evaluations/s; best %.9g (gap %.3g%%)\n", t_ga,
              static_cast<double>(ga->evaluations) / t_ga, ga->best_fitness,
              100 * (opt.fitness - ga->best_fitness) / opt.fitness);
  // A digest of the GA run (best candidate, iteration, the whole trace): equal
  // before and after a change that must keep results bit-identical.
  uint64_t h = 1469598103934665603ULL;
  auto mix = [&h](uint64_t x) {
    for (int b = 0; b < 8; ++b) h = (h ^ ((x >> (8 * b)) & 0xff)) * 1099511628211ULL;
  };
  mix(ga->best);
  mix(static_cast<uint64_t>(ga->best_iteration));
  for (size_t i = 0; i < ga->trace.iteration.size(); ++i) {
    mix(static_cast<uint64_t>(ga->trace.iteration[i]));
    mix(std::bit_cast<uint64_t>(ga->trace.best[i]));
    mix(std::bit_cast<uint64_t>(ga->trace.mean[i]));
  }
  std::printf("  GA result digest (FNV-1a of best, best_iteration, trace): %016llx; fitness computed for %.1f%% of "
              "evaluations\n",
              static_cast<unsigned long long>(h),
              100.0 * static_cast<double>(ga->fitness_computed) / static_cast<double>(ga->evaluations));
  std::printf("  ratios: GA / exact %.0fx, brute force / exact %.1fx\n", t_ga / t_exact, do_brute ? t_brute / t_exact : 0.0);
  if (brute.fitness != opt.fitness || brute.candidate != opt.candidate || ga->best_fitness > opt.fitness) {
    std::fprintf(stderr, "exact_bench: the exact optimum disagrees with the brute force or the GA\n");
    return 1;
  }
  return 0;
}
