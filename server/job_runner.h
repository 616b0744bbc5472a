// Runs one resolved job in-process through the core stages and packs the
// result into the proto. No science here: stage logic lives in core/.
//
// Thread safety: RunJob may be called concurrently for different jobs.
#ifndef GAGA_SERVER_JOB_RUNNER_H_
#define GAGA_SERVER_JOB_RUNNER_H_

#include "absl/status/statusor.h"
#include "core/explore.h"
#include "gaga/v1/job.pb.h"
#include "server/job_spec.h"

namespace gaga {

struct RunOptions {
  int threads = 0;  // 0 = hardware concurrency
  StageControl control;
};

absl::StatusOr<v1::JobResult> RunJob(const ResolvedJob& job, const RunOptions& options);

}  // namespace gaga

#endif  // GAGA_SERVER_JOB_RUNNER_H_
