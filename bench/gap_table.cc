// The GA's gap to the exact optimum (core/exact.h): for each built-in model and
// limb pair, the bipedal Find Path problem of a default job (default
// sampling, organize and weights), solved exactly once and by the GA at its
// defaults (population 1000, 10,000 iterations) for seeds 1..N.
//
// Usage: gap_table [seeds (default 10)] [model ...] (default: dog, reptile,
// apatosaurus, triceratops, tyrannosaurus). Prints one row per limb pair.
// gap_table quad [seeds] [model ...]: the quadrupedal job instead (default
// spec, 2 threads), against the exact optimum of Find Quad Path
// (core/exact_quad.h) or, when that search would visit more than
// GAP_TABLE_MAX_HIND_PAIRS hind pairs (default 2,000,000), its proven bound.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "bench/bench_util.h"
#include "bench/quad_spaces.h"
#include "core/exact.h"
#include "core/exact_quad.h"
#include "core/pipeline.h"

namespace {

using namespace gaga;

// M, SD (n - 1), min and max of a sample.
struct Spread {
  double m = 0, sd = 0, min = 0, max = 0;
};
Spread SpreadOf(const std::vector<double>& x) {
  Spread s;
  if (x.empty()) return s;
  for (double v : x) s.m += v;
  s.m /= static_cast<double>(x.size());
  for (double v : x) s.sd += (v - s.m) * (v - s.m);
  s.sd = x.size() > 1 ? std::sqrt(s.sd / static_cast<double>(x.size() - 1)) : 0;
  s.min = *std::min_element(x.begin(), x.end());
  s.max = *std::max_element(x.begin(), x.end());
  return s;
}

// The quadrupedal job per model: the GA's best over the seeds against the
// exact optimum (core/exact_quad.h) when its search completes within
// max_hind_pairs, else against the best proven bound (the exact search's, at
// most QuadFitnessBound's).
int QuadTable(int seeds, std::vector<std::string> models, int64_t max_hind_pairs) {
  if (models.empty()) models = {"dog", "reptile", "apatosaurus", "triceratops"};
  const int threads = 2;
  std::printf("Quadrupedal GA gap to the exact optimum (or the proven bound), default job spec, %d seeds (1..%d), "
              "%d threads\n",
              seeds, seeds, threads);
  std::printf("%-12s %10s %10s %10s %10s | %10s %10s %8s %9s %7s | %10s %7s %8s %8s %8s\n", "model", "ga_M", "ga_SD",
              "ga_min", "ga_max", "biped_bnd", "optimum", "kind", "visited", "opt_s", "gap_M", "gap_SD", "gap_min",
              "gap_max", "ga_s");
  for (const std::string& name : models) {
    absl::StatusOr<Model> model = bench::LoadQuadrupedOrExit(name);
    QuadSpec spec;
    bench::QuadSpaces q;
    if (absl::Status st = bench::BuildQuadSpaces(*model, spec, threads, &q); !st.ok()) {
      std::printf("%-12s no gait at the defaults: %s\n", name.c_str(), std::string(st.message()).c_str());
      continue;
    }
    absl::StatusOr<OptimumReport> bound = QuadFitnessBound(q.hind, q.hind_tc, q.fore, q.fore_tc, spec);
    bench::CheckOrExit(bound.status());
    // The GA runs share their fore lists (as a study's repeats do); the exact
    // search then starts from them too (its time is measured on a fresh
    // problem by exact_bench quad).
    QuadListCache lists;
    std::vector<double> best, t_ga;
    for (int s = 1; s <= seeds; ++s) {
      QuadSpec run = spec;
      run.find_path.ga.seed = static_cast<uint64_t>(s);
      const double t1 = bench::Now();
      absl::StatusOr<QuadPathResult> r =
          RunFindQuadPathStage(q.hind, q.hind_tc, q.fore, q.fore_tc, q.trunk, run, threads, {}, &lists, "gap");
      t_ga.push_back(bench::Now() - t1);
      bench::CheckOrExit(r.status());
      best.push_back(r->ga.best_fitness);
    }
    const QuadProblemParams params = bench::QuadParamsFor(q, spec, threads);
    absl::StatusOr<QuadProblem> problem = QuadProblem::Build(q.hind, q.hind_tc, q.fore, q.fore_tc, q.trunk, params);
    bench::CheckOrExit(problem.status());
    if (auto l = lists.Get("gap")) bench::CheckOrExit(problem->ImportLists(*l));
    QuadExactParams ep;
    ep.max_hind_pairs = max_hind_pairs;
    const double t0 = bench::Now();
    absl::StatusOr<QuadOptimum> opt = SolveQuadExact(*problem, q.hind, q.hind_tc, q.fore, q.fore_tc, params, ep);
    const double t_opt = bench::Now() - t0;
    bench::CheckOrExit(opt.status());
    const double ref = opt->bound_fitness;  // the optimum when complete
    std::vector<double> gaps;
    for (size_t i = 0; i < best.size(); ++i) {
      if (best[i] > ref || ref > bound->fitness) {
        std::fprintf(stderr, "%s seed %zu: the GA (%.17g) beat the optimum or bound (%.17g), or that the bipedal bound\n",
                     name.c_str(), i + 1, best[i], ref);
        return 1;
      }
      gaps.push_back((ref - best[i]) / ref);
    }
    const Spread b = SpreadOf(best), g = SpreadOf(gaps), t = SpreadOf(t_ga);
    std::printf("%-12s %10.6g %10.3g %10.6g %10.6g | %10.6g %10.6g %8s %9lld %7.2f | %9.2f%% %6.2f%% %7.2f%% %7.2f%% "
                "%8.2f\n",
                name.c_str(), b.m, b.sd, b.min, b.max, bound->fitness, ref, opt->complete ? "exact" : "bound",
                static_cast<long long>(opt->hind_pairs_visited), t_opt, 100 * g.m, 100 * g.sd, 100 * g.min,
                100 * g.max, t.m);
    std::fflush(stdout);
  }
  std::printf("ga_*: the GA's best fitness over the seeds (M, SD, min, max); biped_bnd: the two bipedal optima's "
              "bound (QuadFitnessBound, ignores the trunk); optimum: the exact optimum (kind exact) or, when the "
              "search stopped at %lld hind pairs, the best proven bound (kind bound); visited: hind pairs it visited; "
              "opt_s: its seconds on the GA runs' lists; gap: (optimum - GA best) / optimum; ga_s: mean seconds "
              "of one GA run (shared lists)\n",
              static_cast<long long>(max_hind_pairs));
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc > 1 && std::string(argv[1]) == "quad") {
    std::vector<std::string> models;
    for (int i = 3; i < argc; ++i) models.push_back(argv[i]);
    const char* limit = std::getenv("GAP_TABLE_MAX_HIND_PAIRS");
    return QuadTable(argc > 2 ? std::atoi(argv[2]) : 10, models, limit ? std::atoll(limit) : 2000000);
  }
  const int seeds = argc > 1 ? std::atoi(argv[1]) : 10;
  std::vector<std::string> models;
  for (int i = 2; i < argc; ++i) models.push_back(argv[i]);
  if (models.empty()) models = {"dog", "reptile", "apatosaurus", "triceratops", "tyrannosaurus"};
  const int threads = 2;
  std::printf("GA gap to the exact optimum, default job spec, %d seeds (1..%d), population 1000 x 10,000 iterations\n",
              seeds, seeds);
  std::printf("%-13s %-4s %4s %11s %9s %8s %10s | %10s %9s %10s %10s | %8s %7s %8s %8s %6s %7s %7s\n", "model",
              "limb", "bits", "pairs", "scored", "exact_s", "optimum", "ga_M", "ga_SD", "ga_min", "ga_max", "gap_M",
              "gap_SD", "gap_min", "gap_max", "at_opt", "ga_s", "ga/ex");
  for (const std::string& name : models) {
    absl::StatusOr<Model> model = LoadModel(name);
    if (!model.ok()) {
      std::fprintf(stderr, "%s: %s\n", name.c_str(), model.status().ToString().c_str());
      return 2;
    }
    for (LimbKind kind : {LimbKind::kHind, LimbKind::kFore}) {
      absl::StatusOr<const Limb*> limb = model->GetLimb(kind);
      if (!limb.ok()) continue;
      BipedSpec spec;
      LimbSpace space;
      ConstrainedSpace cs;
      bench::CheckOrExit(RunExploreStage(**limb, spec.sampling, threads, {}, &space));
      if (absl::Status st = RunOrganizeStage(**limb, space, spec.organize, threads, {}, &cs); !st.ok()) {
        std::printf("%-14s %-5s no gait at the defaults: %s\n", name.c_str(), std::string(LimbKindName(kind)).c_str(),
                    std::string(st.message()).c_str());
        continue;
      }
      absl::StatusOr<BipedProblem> problem =
          BipedProblem::Build(space, cs, spec.find_path.weights, space.hip_height_cm);
      bench::CheckOrExit(problem.status());
      const double t0 = bench::Now();
      absl::StatusOr<BipedOptimum> opt = SolveBipedExact(*problem);
      const double t_exact = bench::Now() - t0;
      bench::CheckOrExit(opt.status());
      std::vector<double> gaps, best;
      double t_ga = 0;
      int at_opt = 0;
      for (int s = 1; s <= seeds; ++s) {
        GaParams g = spec.find_path.ga;
        g.seed = static_cast<uint64_t>(s);
        const double t1 = bench::Now();
        absl::StatusOr<GaResult> r = RunGa(*problem, g);
        t_ga += bench::Now() - t1;
        bench::CheckOrExit(r.status());
        if (r->best_fitness > opt->fitness) {
          std::fprintf(stderr, "%s %s seed %d: the GA beat the exact optimum (%.17g > %.17g)\n", name.c_str(),
                       std::string(LimbKindName(kind)).c_str(), s, r->best_fitness, opt->fitness);
          return 1;
        }
        gaps.push_back((opt->fitness - r->best_fitness) / opt->fitness);
        best.push_back(r->best_fitness);
        at_opt += r->best_fitness == opt->fitness;
      }
      const Spread b = SpreadOf(best), g = SpreadOf(gaps);
      std::printf("%-13s %-4s %4d %11lld %9lld %8.4f %10.6g | %10.6g %9.3g %10.6g %10.6g | %7.2f%% %6.2f%% %7.2f%% "
                  "%7.2f%% %3d/%-2d %7.3f %7.0f\n",
                  name.c_str(), std::string(LimbKindName(kind)).c_str(), problem->bits(),
                  static_cast<long long>(opt->pairs), static_cast<long long>(opt->pairs_scored), t_exact, opt->fitness,
                  b.m, b.sd, b.min, b.max, 100 * g.m, 100 * g.sd, 100 * g.min, 100 * g.max, at_opt, seeds,
                  t_ga / seeds, t_ga / seeds / t_exact);
      std::fflush(stdout);
    }
  }
  std::printf("ga_*: the GA's best fitness over the seeds (M, SD, min, max); gap: (optimum - GA best) / optimum "
              "over the seeds; at_opt: seeds whose GA best equals the optimum; "
              "ga_s: mean seconds of one GA run (1 thread); exact_s: one exact solve (1 thread)\n");
  return 0;
}
