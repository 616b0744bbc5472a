#include "server/executor.h"

#include "absl/strings/str_cat.h"
#include "storage/stage_store.h"

namespace gaga {

const char* TaskStateName(TaskState s) {
  switch (s) {
    case TaskState::kSubmitting: return "SUBMITTING";
    case TaskState::kQueued: return "QUEUED";
    case TaskState::kRunning: return "RUNNING";
    case TaskState::kSucceeded: return "SUCCEEDED";
    case TaskState::kFailed: return "FAILED";
    case TaskState::kCancelled: return "CANCELLED";
  }
  return "UNKNOWN";
}

absl::StatusOr<JobOutput> LocalExecutor::Run(const ExecutionRequest& request) {
  RunOptions opts;
  opts.threads = request.threads;
  opts.control.cancelled = request.cancelled;
  opts.cache = cache_;
  opts.single_flight = &single_flight_;
  opts.quad_lists = &quad_lists_;
  opts.memory = &memory_;
  opts.holder = request.job_id;
  opts.on_stage = request.on_stage;
  if (request.on_detail) {
    auto on_detail = request.on_detail;
    opts.on_wait = [on_detail](const char* stage, const std::string& holder) {
      on_detail(holder.empty() ? ""
                               : absl::StrCat("waiting for job ", holder, " computing the same ", stage, " output"));
    };
  }
  return RunJob(*request.job, opts);
}

}  // namespace gaga
