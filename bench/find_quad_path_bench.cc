// Find Quad Path benchmark: the quadrupedal GA alone (10,000 iterations of
// population 1000 by default) for each model, as the children of one study
// data point run it: a first run that computes its fore lists, then repeats
// with other seeds that take them from a QuadListCache. The spaces (explore,
// organize, trunk constraint) are built first on 2 threads and not measured.
// Per run it prints CPU-seconds (this process, every thread) and wall
// seconds, and a digest of the result: the best fitness's bits in hex, the
// best candidate, the iteration that found it, and a hash of the whole
// convergence trace (iterations, best-so-far and mean bits), so two builds
// can be checked for bit-identical results.
//
//   find_quad_path_bench [--threads N] [--repeats R] [--iterations G] [--phase P]... [model...]
//
// Defaults: 1 thread (a study child's), 2 runs per model, 10,000 iterations,
// phase 0.5, models apatosaurus dog triceratops reptile (the reptile at 0.3
// hip heights, its study walk).
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <string>
#include <vector>

#include "bench/bench_util.h"
#include "core/pipeline.h"

namespace {

uint64_t Bits(double x) {
  uint64_t b;
  std::memcpy(&b, &x, sizeof b);
  return b;
}

uint64_t TraceHash(const gaga::GaResult& r) {
  gaga::bench::Fnv h;
  h.Add(r.trace.iteration.size());
  for (size_t i = 0; i < r.trace.iteration.size(); ++i) {
    h.Add(static_cast<uint64_t>(r.trace.iteration[i]));
    h.Add(Bits(r.trace.best[i]));
    h.Add(Bits(r.trace.mean[i]));
  }
  h.Add(static_cast<uint64_t>(r.evaluations));
  h.Add(static_cast<uint64_t>(r.fitness_computed));
  return h.h;
}

}  // namespace

int main(int argc, char** argv) {
  using namespace gaga;
  int threads = 1, repeats = 2, iterations = 10000;
  std::vector<double> phases;
  std::vector<std::string> models;
  for (int k = 1; k < argc; ++k) {
    const std::string a = argv[k];
    const bool has_value = k + 1 < argc;
    if (a == "--threads" && has_value) {
      threads = std::atoi(argv[++k]);
    } else if (a == "--repeats" && has_value) {
      repeats = std::atoi(argv[++k]);
    } else if (a == "--iterations" && has_value) {
      iterations = std::atoi(argv[++k]);
    } else if (a == "--phase" && has_value) {
      phases.push_back(std::atof(argv[++k]));
    } else if (a.rfind("--", 0) == 0) {
      std::fprintf(stderr, "usage: find_quad_path_bench [--threads N] [--repeats R] [--iterations G] [--phase P]... "
                           "[model...]\n");
      return 2;
    } else {
      models.push_back(a);
    }
  }
  if (phases.empty()) phases = {0.5};
  if (models.empty()) models = {"apatosaurus", "dog", "triceratops", "reptile"};
  const auto check = bench::CheckOrExit;
  std::printf("Find Quad Path: %d thread(s), %d run(s) per point (seeds 1-%d, the later ones reusing the first's fore "
              "lists), %d iterations\n",
              threads, repeats, repeats, iterations);
  std::printf("%-12s %5s %4s %8s %8s %7s %7s  %s\n", "model", "p", "seed", "cpu s", "wall s", "lists", "reused",
              "digest: fitness bits, candidate, iteration, trace hash");
  double cpu_total = 0, cpu_first = 0;
  for (const std::string& name : models) {
    const absl::StatusOr<Model> model = bench::LoadQuadrupedOrExit(name);
    QuadSpec spec;
    spec.find_path.ga.iterations = iterations;
    spec.hind_organize.step_length_hip_heights = bench::StudyStepHipHeights(name);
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
    check(ApplyTrunkConstraint(hind, hind_cs, fore, fore_cs, trunk, ResolveTrunkMatch(spec, hind_cs, fore_cs), 2, {},
                               &hind_tc, &fore_tc, nullptr));
    for (double p : phases) {
      spec.ipsilateral_phase = p;
      QuadListCache lists;  // one data point's runs share their lists
      for (int s = 0; s < repeats; ++s) {
        spec.find_path.ga.seed = 1 + static_cast<uint64_t>(s);
        const double c0 = bench::CpuNow(), t0 = bench::Now();
        absl::StatusOr<QuadPathResult> path =
            RunFindQuadPathStage(hind, hind_tc, fore, fore_tc, trunk, spec, threads, {}, &lists, "point");
        const double cpu = bench::CpuNow() - c0, wall = bench::Now() - t0;
        check(path.status());
        cpu_total += cpu;
        if (s == 0) cpu_first += cpu;
        std::printf("%-12s %5.2f %4d %8.3f %8.3f %7zu %7zu  %016llx %016llx %5d %016llx\n", name.c_str(), p, s + 1, cpu,
                    wall, path->memoised_lists, path->reused_lists,
                    static_cast<unsigned long long>(Bits(path->ga.best_fitness)),
                    static_cast<unsigned long long>(path->ga.best), path->ga.best_iteration,
                    static_cast<unsigned long long>(TraceHash(path->ga)));
        std::fflush(stdout);
      }
    }
  }
  std::printf("total: %.3f CPU-s (first runs %.3f, repeats %.3f)\n", cpu_total, cpu_first, cpu_total - cpu_first);
  return 0;
}
