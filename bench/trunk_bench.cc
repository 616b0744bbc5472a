// Trunk constraint benchmark: Explore Space, Organize and Explore Trunk Space
// for a built-in quadruped (defaults; the reptile with the 0.3 hip-height
// step of its study files), then ApplyTrunkConstraint timed alone
// (wall and CPU-seconds of this process, per phase), and a digest of what it
// keeps: FNV-1a over the counts and the kept hind and fore sample lists. The
// digest must not change when the constraint gets faster.
//
// Usage: trunk_bench [dog|reptile|apatosaurus|triceratops] [--threads N]
//                    [--repeats N] [--batch N]
// --threads: threads of the constraint (default 2; the stages before it run
// on 2); --repeats: runs of the constraint (each timed, the digest checked
// equal); --batch: its max_batch_predictions.
#include <time.h>

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "bench/bench_util.h"
#include "core/pipeline.h"

namespace {

uint64_t Digest(const gaga::ConstrainedSpace& hind, const gaga::ConstrainedSpace& fore) {
  gaga::bench::Fnv f;
  f.Add(uint64_t{hind.samples.size()});
  for (uint32_t s : hind.samples) f.Add(uint64_t{s});
  f.Add(uint64_t{fore.samples.size()});
  for (uint32_t s : fore.samples) f.Add(uint64_t{s});
  return f.h;
}

}  // namespace

int main(int argc, char** argv) {
  using namespace gaga;
  std::string name = "dog";
  int threads = 2, repeats = 1;
  int64_t batch = kTrunkPredictionBatch;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--threads" && i + 1 < argc) {
      threads = std::atoi(argv[++i]);
    } else if (a == "--repeats" && i + 1 < argc) {
      repeats = std::max(1, std::atoi(argv[++i]));
    } else if (a == "--batch" && i + 1 < argc) {
      batch = std::atoll(argv[++i]);
    } else if (!a.empty() && a[0] != '-') {
      name = a;
    } else {
      std::fprintf(stderr, "usage: trunk_bench [model] [--threads N] [--repeats N] [--batch N]\n");
      return 2;
    }
  }
  const absl::StatusOr<Model> model = bench::LoadQuadrupedOrExit(name);
  const auto check = bench::CheckOrExit;
  QuadSpec spec;
  spec.hind_organize.step_length_hip_heights = bench::StudyStepHipHeights(name);
  const int stage_threads = 2;
  LimbSpace hind, fore;
  ConstrainedSpace hind_cs, fore_cs;
  TrunkSpace trunk;
  const double t0 = bench::Now();
  check(RunExploreStage(model->hind, spec.sampling, stage_threads, {}, &hind));
  check(RunExploreStage(*model->fore, spec.sampling, stage_threads, {}, &fore));
  check(RunOrganizeStage(model->hind, hind, spec.hind_organize, stage_threads, {}, &hind_cs));
  absl::StatusOr<OrganizeParams> hp = ResolveOrganizeParams(model->hind, spec.sampling, spec.hind_organize);
  check(hp.status());
  check(RunOrganizeStage(*model->fore, fore, ResolveForeOrganizeSpec(spec, *hp), stage_threads, {}, &fore_cs));
  check(RunExploreTrunkStage(*model, hind, fore, spec.trunk_sampling, &trunk));
  const TrunkMatch match = ResolveTrunkMatch(spec, hind_cs, fore_cs);
  std::printf("Trunk constraint: %s, hind %lld fore %lld constrained, %d trunk samples, tolerance %.2f deg, box %.2f cm, "
              "%d threads (spaces built in %.1f s)\n",
              name.c_str(), static_cast<long long>(hind_cs.ConstrainedCount()),
              static_cast<long long>(fore_cs.ConstrainedCount()), trunk.size(), match.tolerance_rad / kDegToRad,
              match.box_cm, threads, bench::Now() - t0);
  uint64_t first = 0;
  for (int r = 0; r < repeats; ++r) {
    ConstrainedSpace hind_tc, fore_tc;
    TrunkConstraintStats st;
    const double w0 = bench::Now(), c0 = bench::CpuNow();
    check(ApplyTrunkConstraint(hind, hind_cs, fore, fore_cs, trunk, match, threads, {}, &hind_tc, &fore_tc, &st,
                               batch));
    const double w1 = bench::Now(), c1 = bench::CpuNow();
    const uint64_t digest = Digest(hind_tc, fore_tc);
    if (r == 0) first = digest;
    std::printf("  run %d: %.3f s wall, %.3f CPU-s (hind %lld -> %lld in %.3f s, fore %lld -> %lld in %.3f s); "
                "digest %016llx%s\n",
                r, w1 - w0, c1 - c0, static_cast<long long>(st.hind_before), static_cast<long long>(st.hind_after),
                st.hind_seconds, static_cast<long long>(st.fore_before), static_cast<long long>(st.fore_after),
                st.fore_seconds, static_cast<unsigned long long>(digest), digest == first ? "" : " (DIFFERS)");
  }
  return 0;
}
