// The job-spec options of issue 6 on top of a resolved job: the §12 model
// operations (JobSpec.scale, .ankle_height, .remove_fdofs), translated into
// core/model_ops.h and applied to the job's Model before any stage runs, and
// refinement (JobSpec.refine, core/refine.h), run after the bipedal Find Path.
//
// Where they hook in:
//   - ResolveJobSpec (server/job_spec.cc) should call, once the model is
//     loaded and before anything reads job.model:
//         ApplyJobOptions(spec, &job, &violations);
//     Until it does, ResolveJobWithOptions below calls it after ResolveJobSpec
//     (the job manager and `gaga-server run` use that), and the
//     `options_applied` flag keeps the two from applying the options twice.
//   - RunJob (server/job_runner.cc) should call, right after the find_path
//     AddStage and before Animate (refinement replaces space, cs and *path):
//         if (absl::Status s = RunRefineStage(job, limb, *organize, threads, stage_control("refine"),
//                                             &space, &cs, &*path, &r); !s.ok()) return s;
//
// Violations name the spec field ("scale[0].factor", "remove_fdofs[1]",
// "refine.fdofs[0]", ...). Thread safety: pure functions; RunRefineStage may
// run concurrently for different jobs.
#ifndef GAGA_SERVER_JOB_OPTIONS_H_
#define GAGA_SERVER_JOB_OPTIONS_H_

#include <optional>
#include <vector>

#include "absl/status/statusor.h"
#include "core/model_ops.h"
#include "core/refine.h"
#include "gaga/v1/job.pb.h"
#include "server/job_spec.h"

namespace gaga {

// The spec's model operations with their ranges checked (no model needed).
ModelOptions ModelOptionsFromSpec(const v1::JobSpec& spec, std::vector<v1::FieldViolation>* violations);
// The spec's refine parameters (nullopt without `refine`), ranges checked.
std::optional<RefineSpec> RefineSpecFromSpec(const v1::JobSpec& spec, std::vector<v1::FieldViolation>* violations);

// Translates and checks the options, applies the model operations to
// job->model (when a model was loaded: job->model.name is non-empty), checks
// refine.fdofs against job->limb, sets job->refine and job->options_applied.
// No-op when job->options_applied is already set.
void ApplyJobOptions(const v1::JobSpec& spec, ResolvedJob* job, std::vector<v1::FieldViolation>* violations);

// ResolveJobSpec, then ApplyJobOptions unless ResolveJobSpec applied them.
absl::StatusOr<ResolvedJob> ResolveJobWithOptions(const v1::JobSpec& spec, bool allow_model_paths,
                                                  const ModelRegistry* models = nullptr);

// Refines the gait when job.refine is set (a no-op otherwise): replaces
// *space, *cs and *path by the refined ones when a step is kept, fills
// result->refine and appends a "refine" stage timing.
absl::Status RunRefineStage(const ResolvedJob& job, const Limb& limb, const OrganizeParams& organize, int threads,
                            const StageControl& control, LimbSpace* space, ConstrainedSpace* cs, PathResult* path,
                            v1::JobResult* result);

}  // namespace gaga

#endif  // GAGA_SERVER_JOB_OPTIONS_H_
