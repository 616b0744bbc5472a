// Run and Collect (server/slurm/slurm_executor.h): one job as one task,
// watched until it ends, its progress and Slurm state forwarded to the job
// manager; a SUCCEEDED task's result and exports read from the spool and the
// stage outputs it computed ingested into the cache.
#include <chrono>

#include "absl/strings/str_cat.h"
#include "server/slurm/slurm_executor.h"
#include "server/slurm/slurm_task.h"
#include "server/slurm/task_files.h"
#include "spdlog/spdlog.h"

namespace gaga {

absl::StatusOr<JobOutput> SlurmExecutor::Run(const ExecutionRequest& request) {
  if (!request.job) return absl::InvalidArgumentError("slurm: no resolved job");
  if (absl::Status s = SubmitTasks(request.job_id, {{request.job_id, request.spec, request.job}}); !s.ok()) {
    std::lock_guard lock(mu_);
    if (detached_) return absl::CancelledError("the server is stopping");
    return s;
  }
  const std::string& id = request.job_id;
  uint64_t seen = 0;
  std::string last_detail, last_stage;
  double last_fraction = -1;
  while (true) {
    TaskStatus st;
    std::string detail;
    bool detached = false, gone = false;
    {
      std::unique_lock lock(mu_);
      changed_.wait_for(lock, std::chrono::milliseconds(50), [&] {
        return versions_[id] != seen || detached_ || (request.cancelled && request.cancelled->load());
      });
      seen = versions_[id];
      detached = detached_;
      auto it = tasks_.find(id);
      if (it == tasks_.end()) {
        gone = true;
      } else {
        const TaskRec& t = *it->second;
        st.state = t.state();
        st.scheduler_id = t.row.slurm_id;
        st.stage = t.stage;
        st.fraction = t.fraction;
        st.error = t.error;
        detail = Describe(t);
      }
    }
    if (gone) return absl::AbortedError(absl::StrCat("slurm: task ", id, " was released while its job ran"));
    if (detached) {
      return absl::CancelledError(absl::StrCat("the server is stopping; Slurm job ", st.scheduler_id,
                                               " is left running and is reattached at the next start"));
    }
    if (request.cancelled && request.cancelled->load()) {
      (void)Cancel(id, {id});
      return absl::CancelledError(absl::StrCat("cancelled; Slurm job ", st.scheduler_id, " cancelled (scancel)"));
    }
    if (st.state == TaskState::kRunning && !st.stage.empty() && request.on_stage &&
        (st.stage != last_stage || st.fraction != last_fraction)) {
      if (const char* stage = StageLiteral(st.stage)) request.on_stage(stage, st.fraction);
      last_stage = st.stage;
      last_fraction = st.fraction;
    }
    if (detail != last_detail && Active(st.state) && request.on_detail) {
      request.on_detail(detail);
      last_detail = detail;
    }
    switch (st.state) {
      case TaskState::kSucceeded: {
        absl::StatusOr<JobOutput> out = Collect(id);
        if (!out.ok()) return out;
        if (request.on_stage) {  // the last stage reported, done (as a local run ends)
          for (auto it = out->result.stages().rbegin(); it != out->result.stages().rend(); ++it) {
            if (const char* stage = StageLiteral(it->stage())) {
              request.on_stage(stage, 1.0);
              break;
            }
          }
        }
        return out;
      }
      case TaskState::kFailed:
        return st.error.ok() ? absl::UnknownError("slurm: the task failed") : st.error;
      case TaskState::kCancelled:
        return absl::CancelledError(absl::StrCat("Slurm job ", st.scheduler_id, " was cancelled"));
      default:
        break;
    }
  }
}

absl::StatusOr<JobOutput> SlurmExecutor::Collect(const std::string& task_id) {
  bool ingest = false;
  std::string slurm_id;
  {
    std::lock_guard lock(mu_);
    auto it = tasks_.find(task_id);
    if (it == tasks_.end()) return absl::NotFoundError(absl::StrCat("slurm: no task '", task_id, "'"));
    if (it->second->state() != TaskState::kSucceeded) {
      return absl::FailedPreconditionError(absl::StrCat("slurm: task '", task_id, "' is ",
                                                        TaskStateName(it->second->state()), ", not SUCCEEDED"));
    }
    ingest = !it->second->ingested;
    slurm_id = it->second->row.slurm_id;
  }
  absl::StatusOr<std::optional<TaskOutcome>> outcome = spool_->ReadOutcome(task_id);
  if (!outcome.ok()) return outcome.status();
  if (!outcome->has_value()) return absl::DataLossError(absl::StrCat("slurm: task '", task_id, "' lost its outcome"));
  absl::StatusOr<v1::JobResult> result = spool_->ReadResult(task_id);
  if (!result.ok()) return result.status();
  JobOutput out;
  out.result = *std::move(result);
  for (const std::string& name : (*outcome)->exports) {
    absl::StatusOr<std::string> data = spool_->ReadExport(task_id, name);
    if (!data.ok()) return data.status();
    out.exports.emplace_back(name, *std::move(data));
  }
  int ingested = 0;
  if (ingest && cache_) {
    absl::StatusOr<int> n = IngestTaskBlobs(*spool_, **outcome, *cache_);
    if (!n.ok()) {
      spdlog::warn("slurm: task {}: its stage outputs were not ingested: {}", task_id, n.status().ToString());
    } else {
      ingested = *n;
    }
  }
  {
    std::lock_guard lock(mu_);
    auto it = tasks_.find(task_id);
    if (ingest && it != tasks_.end() && !it->second->ingested) {
      it->second->ingested = true;
      ++collected_count_;
    }
  }
  if (ingest) {
    spdlog::info("slurm: task {}: ingested the result of Slurm job {} (node {}, {:.2f} s): {} exports, {} new stage "
                 "output(s) into the cache",
                 task_id, slurm_id, (*outcome)->host, (*outcome)->seconds, out.exports.size(), ingested);
  }
  return out;
}

}  // namespace gaga
