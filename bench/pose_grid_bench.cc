// Pose-grid benchmark: Find Quad Path at a phase between the hind
// key events, as the repeats of one study data point (the runs share their
// fore lists through a QuadListCache), with exact per-pair lists
// (quad.pose_grid 0, the baseline) and on the pose grid, in the same run on
// one thread. Reports per grid: seconds per run, fore lists computed, mean
// fitness, and the realised trunk join of each best candidate on the exact
// hind pose (MeasureTrunkJoins: at most 1 is within the trunk rule).
//
//   pose_grid_bench [model] [phase] [repeats] [grid ...]
//   pose_grid_bench apatosaurus 0.2 3 0 0.5 1
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "bench/bench_util.h"
#include "core/pipeline.h"
#include "server/spec/model_io.h"


int main(int argc, char** argv) {
  using namespace gaga;
  const std::string name = argc > 1 ? argv[1] : "apatosaurus";
  const double phase = argc > 2 ? std::atof(argv[2]) : 0.2;
  const int repeats = argc > 3 ? std::atoi(argv[3]) : 3;
  std::vector<double> grids;
  for (int k = 4; k < argc; ++k) grids.push_back(std::atof(argv[k]));
  if (grids.empty()) grids = {0.0, 0.5, 1.0};
  const absl::StatusOr<Model> model = bench::LoadQuadrupedOrExit(name);
  QuadSpec spec;
  spec.ipsilateral_phase = phase;
  spec.hind_organize.step_length_hip_heights = bench::StudyStepHipHeights(name);
  const auto check = bench::CheckOrExit;
  // The spaces, on 2 threads (not measured).
  LimbSpace hind, fore;
  ConstrainedSpace hind_cs, fore_cs, hind_tc, fore_tc;
  TrunkSpace trunk;
  check(RunExploreStage(model->hind, spec.sampling, 2, {}, &hind));
  check(RunExploreStage(*model->fore, spec.sampling, 2, {}, &fore));
  check(RunOrganizeStage(model->hind, hind, spec.hind_organize, 2, {}, &hind_cs));
  absl::StatusOr<OrganizeParams> hp = ResolveOrganizeParams(model->hind, spec.sampling, spec.hind_organize);
  check(hp.status());
  check(RunOrganizeStage(*model->fore, fore, ResolveForeOrganizeSpec(spec, *hp), 2, {}, &fore_cs));
  check(RunExploreTrunkStage(*model, hind, fore, spec.trunk_sampling, &trunk));
  const TrunkMatch match = ResolveTrunkMatch(spec, hind_cs, fore_cs);
  check(ApplyTrunkConstraint(hind, hind_cs, fore, fore_cs, trunk, match, 2, {}, &hind_tc, &fore_tc, nullptr));
  const TrunkMatch tc_match = ResolveTrunkMatch(spec, hind_tc, fore_tc);
  std::printf("%s, p %.2f, %d repeats (seeds 1-%d) on 1 thread, trunk rule %.2f deg / %.2f cm\n", name.c_str(), phase,
              repeats, repeats, tc_match.tolerance_rad * kRadToDeg, tc_match.box_cm);
  std::printf("%-6s %10s %10s %12s %10s %16s %16s\n", "grid", "s/run", "vs exact", "lists/run", "fitness",
              "join RD mean/max", "join RLU mean/max");
  double baseline = 0;
  for (double grid : grids) {
    spec.pose_grid = grid;
    QuadListCache lists;  // one data point's repeats share their lists
    double seconds = 0, fitness = 0, rd_sum = 0, rd_max = 0, rlu_sum = 0, rlu_max = 0;
    size_t computed = 0;
    int joined = 0;
    for (int s = 0; s < repeats; ++s) {
      spec.find_path.ga.seed = 1 + static_cast<uint64_t>(s);
      const double t0 = bench::Now();
      absl::StatusOr<QuadPathResult> path =
          RunFindQuadPathStage(hind, hind_tc, fore, fore_tc, trunk, spec, 1, {}, &lists, "point");
      check(path.status());
      seconds += bench::Now() - t0;
      computed += path->memoised_lists;
      fitness += path->ga.best_fitness;
      if (path->best.fore.rd == kNoSample || path->best.fore.rlu == kNoSample) continue;
      const TrunkJoins j = MeasureTrunkJoins(hind, hind_tc, fore, fore_tc, trunk, tc_match, path->best, phase);
      rd_sum += j.rd.normalised;
      rlu_sum += j.rlu.normalised;
      rd_max = std::max(rd_max, j.rd.normalised);
      rlu_max = std::max(rlu_max, j.rlu.normalised);
      ++joined;
    }
    const double per_run = seconds / repeats;
    if (grid == grids.front()) baseline = per_run;
    std::printf("%-6.2f %10.2f %9.2fx %12zu %10.5f %8.2f/%-7.2f %8.2f/%-7.2f\n", grid, per_run, baseline / per_run,
                computed / static_cast<size_t>(repeats), fitness / repeats, joined ? rd_sum / joined : 0.0, rd_max,
                joined ? rlu_sum / joined : 0.0, rlu_max);
    std::fflush(stdout);
  }
  return 0;
}
