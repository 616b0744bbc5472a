#include "server/job_runner.h"

#include <chrono>
#include <thread>

namespace gaga {

absl::StatusOr<v1::JobResult> RunJob(const ResolvedJob& job, const RunOptions& options) {
  absl::StatusOr<const Limb*> limb = job.model.GetLimb(job.limb);
  if (!limb.ok()) return limb.status();
  absl::StatusOr<NeutralPlacement> neutral = ComputeNeutralPlacement(**limb);
  if (!neutral.ok()) return neutral.status();
  absl::StatusOr<FdofGrid> grid = BuildFdofGrid(**limb, job.sampling);
  if (!grid.ok()) return grid.status();

  const int threads = options.threads > 0 ? options.threads : static_cast<int>(std::thread::hardware_concurrency());
  LimbSpace space;
  const auto t0 = std::chrono::steady_clock::now();
  if (absl::Status s = ExploreLimb(**limb, *neutral, *std::move(grid), {threads, options.control}, &space); !s.ok()) {
    return s;
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  v1::JobResult result;
  result.set_model(job.model.name);
  result.set_limb(std::string(LimbKindName(job.limb)));
  v1::ExploreResult* e = result.mutable_explore();
  e->set_sample_count(static_cast<uint64_t>(space.size()));
  for (const Joint& j : (*limb)->joints) {
    for (const Fdof& f : j.fdofs) e->add_fdof_names(f.name);
  }
  for (int i = 0; i < space.grid.FdofCount(); ++i) e->add_fdof_sample_counts(static_cast<uint32_t>(space.grid.Count(i)));
  e->set_hip_height_cm(space.hip_height_cm);
  const Aabb box = BoundingBox(space);
  for (int a = 0; a < 3; ++a) {
    e->mutable_bounding_box()->add_min_cm(box.min[a]);
    e->mutable_bounding_box()->add_max_cm(box.max[a]);
  }
  e->set_seconds(seconds);
  e->set_threads(static_cast<uint32_t>(threads));
  e->set_bytes(static_cast<uint64_t>(space.size()) * 24);
  return result;
}

}  // namespace gaga
