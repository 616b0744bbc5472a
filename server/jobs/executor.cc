#include "server/jobs/executor.h"

#include <unistd.h>

#include <algorithm>

#include "absl/strings/str_cat.h"
#include "server/run/exception_status.h"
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

size_t DefaultSpaceMemoryBytes() {
  const long pages = sysconf(_SC_PHYS_PAGES), page = sysconf(_SC_PAGE_SIZE);
  const size_t physical = pages > 0 && page > 0 ? static_cast<size_t>(pages) * static_cast<size_t>(page) : 0;
  const size_t cap = size_t{4} << 30;
  return physical > 0 ? std::min(cap, physical / 4) : (size_t{2} << 30);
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
  // While the job waits for another job's stage output its core is lent; it
  // takes one back (before any queued job starts) when the wait ends.
  JobCore* core = request.core;
  const std::atomic<bool>* cancelled = request.cancelled;
  auto on_detail = request.on_detail;
  opts.on_wait = [on_detail, core, cancelled](const char* stage, const std::string& holder) {
    if (core && !holder.empty()) core->Lend();
    if (core && holder.empty()) (void)core->Reclaim([cancelled] { return cancelled && cancelled->load(); });
    if (!on_detail) return;
    on_detail(holder.empty() ? "" : absl::StrCat("waiting for job ", holder, " computing the same ", stage, " output"));
  };
  // The stages' parallel loops borrow the budget's idle cores.
  internal::CpuBudget::Scope lend(core ? core->budget() : nullptr);
  // An exception from a stage (an allocation that failed, say) ends this job
  // with its status; it never reaches the worker thread.
  absl::StatusOr<JobOutput> out = absl::UnknownError("not run");
  try {
    out = RunJob(*request.job, opts);
  } catch (...) {
    out = StatusFromCurrentException("job runner");
  }
  return out;  // (a wait a cancel cut short leaves the core lent: JobCore counts it)
}

}  // namespace gaga
