#include "core/refine.h"

#include <algorithm>
#include <chrono>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace gaga {
namespace {

double Now() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

// Sorted, without duplicates (values equal to 1e-12 are one).
std::vector<double> SortedUnique(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  std::vector<double> out;
  for (double x : v)
    if (out.empty() || x - out.back() > 1e-12) out.push_back(x);
  return out;
}

}  // namespace

absl::Status RefineBipedGait(const Limb& limb, const OrganizeParams& organize, const FindPathSpec& find_path,
                             const RefineSpec& spec, int threads, const StageControl& control, LimbSpace* space,
                             ConstrainedSpace* cs, PathResult* path, RefineReport* report) {
  const double t_start = Now();
  if (!(spec.resolution_deg > 0) || !std::isfinite(spec.resolution_deg)) {
    return absl::InvalidArgumentError("refine.resolution_deg: must be > 0");
  }
  if (!(spec.translational_resolution_cm > 0) || !std::isfinite(spec.translational_resolution_cm)) {
    return absl::InvalidArgumentError("refine.translational_resolution_cm: must be > 0");
  }
  std::vector<const Fdof*> fdofs;
  for (const Joint& j : limb.joints)
    for (const Fdof& f : j.fdofs) fdofs.push_back(&f);
  const int n = static_cast<int>(fdofs.size());
  if (space->grid.FdofCount() != n) return absl::InvalidArgumentError("refine: the space does not belong to the limb");
  std::vector<int> order;
  if (spec.fdofs.empty()) {
    for (int i = 0; i < n; ++i) order.push_back(i);
  } else {
    for (size_t k = 0; k < spec.fdofs.size(); ++k) {
      int found = -1;
      for (int i = 0; i < n; ++i)
        if (fdofs[i]->name == spec.fdofs[k]) found = i;
      if (found < 0) {
        return absl::InvalidArgumentError(
            absl::StrCat("refine.fdofs[", k, "]: the limb has no FDOF '", spec.fdofs[k], "'"));
      }
      order.push_back(found);
    }
  }
  absl::StatusOr<NeutralPlacement> neutral = ComputeNeutralPlacement(limb);
  if (!neutral.ok()) return neutral.status();
  SamplingParams fine;
  fine.angular_resolution_deg = spec.resolution_deg;
  fine.translational_resolution_cm = spec.translational_resolution_cm;
  fine.rule = SamplingRule::kSpec;
  StageControl quiet;  // the inner stages poll the flag but report no progress of their own
  quiet.cancelled = control.cancelled;

  report->fitness_before = path->ga.best_fitness;
  report->steps.clear();
  for (size_t step = 0; step < order.size(); ++step) {
    const double t0 = Now();
    const int f = order[step];
    RefineStepReport r;
    r.fdof = fdofs[f]->name;
    r.fitness_before = path->ga.best_fitness;
    // The four sampled keyframes of the current gait and their FDOF values.
    const uint32_t keys[4] = {cs->samples[path->pair.rd], cs->samples[path->pair.rlu], cs->siblings[path->pair.rd],
                              cs->siblings[path->pair.rlu]};
    std::vector<std::vector<double>> values(n);
    std::vector<double> decoded(n);
    for (uint32_t key : keys) {
      space->grid.Decode(key, decoded);
      for (int g = 0; g < n; ++g) values[g].push_back(decoded[g]);
    }
    if (const int64_t count = FdofSampleCount(*fdofs[f], fine); count > kMaxLimbSamples) {
      return absl::ResourceExhaustedError(absl::StrCat("refine.resolution_deg: FDOF '", fdofs[f]->name, "' would have ",
                                                       static_cast<double>(count), " samples, more than ",
                                                       kMaxLimbSamples, "; use a coarser resolution"));
    }
    std::vector<double> swept = SampleFdof(*fdofs[f], fine);
    swept.insert(swept.end(), values[f].begin(), values[f].end());
    values[f] = swept;
    for (auto& v : values) v = SortedUnique(std::move(v));
    absl::StatusOr<FdofGrid> grid = MakeFdofGrid(std::move(values), "refine.resolution_deg");
    if (!grid.ok()) return grid.status();
    LimbSpace refined;
    if (absl::Status s = ExploreLimb(limb, *neutral, *std::move(grid), {threads, quiet}, &refined); !s.ok()) return s;
    refined.sampling = space->sampling;
    r.sample_count = refined.size();
    if (control.IsCancelled()) return absl::CancelledError("refine: cancelled");

    // The same organize parameters on the same box grid: the current pairs
    // keep their boxes, slices and the front, so they stay candidates.
    OrganizeParams p = organize;
    p.grid = &cs->grid;
    p.threads = threads;
    p.control = quiet;
    ConstrainedSpace refined_cs;
    absl::Status organized = OrganizeSpace(refined, p, &refined_cs);
    if (organized.code() == absl::StatusCode::kCancelled) return organized;
    absl::StatusOr<PathResult> refined_path = absl::UnknownError("not run");
    if (!organized.ok()) {
      r.note = absl::StrCat("the refined space could not be organized: ", organized.message());
    } else {
      r.constrained_count = refined_cs.ConstrainedCount();
      refined_path = RunFindPathStage(refined, refined_cs, find_path, quiet);
      if (refined_path.status().code() == absl::StatusCode::kCancelled) return refined_path.status();
      if (!refined_path.ok()) {
        r.note = absl::StrCat("no gait on the refined space: ", refined_path.status().message());
      } else {
        r.refined_fitness = refined_path->ga.best_fitness;
        if (r.refined_fitness >= r.fitness_before) {
          r.accepted = true;
        } else {
          r.note = "the rerun found a lower fitness; the current gait stays";
        }
      }
    }
    if (r.accepted) {
      *space = std::move(refined);
      *cs = std::move(refined_cs);
      *path = *std::move(refined_path);
    }
    r.fitness_after = path->ga.best_fitness;
    r.seconds = Now() - t0;
    report->steps.push_back(std::move(r));
    if (control.on_progress) control.on_progress(static_cast<double>(step + 1) / static_cast<double>(order.size()));
  }
  report->fitness_after = path->ga.best_fitness;
  report->seconds = Now() - t_start;
  return absl::OkStatus();
}

}  // namespace gaga
