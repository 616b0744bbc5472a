// JobManager's study children as one batch of a batch executor (Slurm's one
// sbatch --array; server/jobs/executor.h): the parent submits every child
// that has not ended, then mirrors each task into its child's record until
// all have ended (see server/jobs/job_manager.h).
#include <deque>
#include <set>

#include "absl/strings/str_cat.h"
#include "common/clock.h"
#include "server/jobs/job_manager.h"
#include "server/run/exception_status.h"
#include "spdlog/spdlog.h"

namespace gaga {

// The children the parent follows: those that have not ended (a child whose
// end is stored, before a restart too, is not in active_ and is never
// submitted).
struct JobManager::Batch {
  BatchExecutor& executor;
  const std::vector<std::string>& ids;
  std::map<std::string, std::shared_ptr<Active>> open;
  bool cancelled = false;  // the parent was cancelled before anything went in
};

namespace {

const absl::Status& LeftForNextStart() {
  static const absl::Status s =
      absl::CancelledError("study: interrupted by shutdown; its tasks are left running for the next start");
  return s;
}

}  // namespace

void JobManager::StartBatchChildLocked(const std::shared_ptr<Active>& c, const std::string& detail) {
  if (c->job.state() != v1::PENDING) return;
  c->log.SetStage("explore");
  c->job.set_state(v1::RUNNING);
  c->job.set_start_time_ms(NowMs());
  c->job.mutable_progress()->set_stage("explore");
  c->started = SteadySeconds();
  Touch(c.get());
  (void)Persist(c->job);
  ScopedJobLog scope(&c->log);
  spdlog::info("running{}{}", detail.empty() ? "" : ": ", detail);
}

void JobManager::EndBatchChild(Batch& b, const std::string& cid, absl::StatusOr<JobOutput> out,
                               const std::string& detail) {
  std::shared_ptr<Active> c = b.open.at(cid);
  b.open.erase(cid);
  if (out.ok() || out.status().code() != absl::StatusCode::kCancelled) {
    std::lock_guard lock(mu_);
    StartBatchChildLocked(c, detail);  // it ended between two polls
  }
  BatchExecutor* e = &b.executor;
  RecordOutcome(cid, c, std::move(out), /*study=*/false, [e, cid] { e->ReleaseTask(cid); });
}

absl::Status JobManager::SubmitBatch(const std::string& id, const std::shared_ptr<Active>& a, Batch& b) {
  std::vector<std::pair<std::string, v1::JobSpec>> specs;
  {
    std::lock_guard lock(mu_);
    for (const auto& [cid, c] : b.open) specs.emplace_back(cid, c->job.spec());
  }
  // Their specs resolved as RunOne resolves a job's; one that no longer
  // resolves (an uploaded model deleted meanwhile) fails as it would there.
  std::deque<ResolvedJob> resolved;  // stable addresses for the requests
  std::vector<TaskRequest> requests;
  for (auto& [cid, spec] : specs) {
    absl::StatusOr<ResolvedJob> r = absl::UnknownError("not resolved");
    try {
      r = ResolveJobSpec(spec, false, options_.models, options_.job_limits);
    } catch (...) {
      r = StatusFromCurrentException("resolving the child's spec");
    }
    if (!r.ok()) {
      EndBatchChild(b, cid, r.status(), "");
      continue;
    }
    resolved.push_back(*std::move(r));
    requests.push_back({cid, std::move(spec), &resolved.back()});
  }
  absl::Status submitted = absl::OkStatus();
  b.cancelled = a->cancel;  // before anything went in: the loop cancels the children
  if (!requests.empty() && !b.cancelled) {
    {
      std::lock_guard lock(mu_);
      a->job.mutable_progress()->set_detail(
          absl::StrCat("submitting ", requests.size(), " child jobs to the ", executor_->name(), " executor"));
      Touch(a.get());
    }
    submitted = b.executor.SubmitTasks(id, requests);
    if (!submitted.ok()) {
      if (b.executor.detached()) return LeftForNextStart();
      spdlog::error("study: submitting its child jobs: {}", submitted.ToString());
    }
    spdlog::info("study: {} child jobs handed to the {} executor as one batch", requests.size(), executor_->name());
  }
  // Tasks of children that ended before a restart (their outcome was stored
  // just before the task was dropped) go; children without a task were
  // refused before the scheduler saw them.
  std::set<std::string> recorded;
  for (const TaskStatus& t : b.executor.Tasks(id)) {
    recorded.insert(t.task_id);
    if (b.open.contains(t.task_id)) continue;
    if (!TaskEnded(t.state)) (void)b.executor.Cancel(id, {t.task_id});
    b.executor.ReleaseTask(t.task_id);
  }
  for (const std::string& cid : b.ids) {
    if (!b.cancelled && b.open.contains(cid) && !recorded.contains(cid)) {
      EndBatchChild(b, cid,
                    submitted.ok() ? absl::InternalError("study: the executor recorded no task for this child")
                                   : submitted,
                    "");
    }
  }
  return absl::OkStatus();
}

bool JobManager::CancelBatchTasks(const std::string& id, const std::shared_ptr<Active>& a, Batch& b) {
  // Cancelled: the parent (all of them), or children on their own.
  std::vector<std::string> stop;
  bool cancel_all = false;
  {
    std::lock_guard lock(mu_);
    cancel_all = a->cancel;
    for (const auto& [cid, c] : b.open) {
      if (cancel_all || c->cancel || !active_.contains(cid)) stop.push_back(cid);
    }
  }
  if (stop.empty()) return cancel_all;
  (void)b.executor.Cancel(id, cancel_all ? std::vector<std::string>{} : stop);
  for (const std::string& cid : stop) {
    bool gone = false;  // CancelJob ended it while it was PENDING
    {
      std::lock_guard lock(mu_);
      gone = !active_.contains(cid);
    }
    if (gone) {
      b.open.erase(cid);
      b.executor.ReleaseTask(cid);
    } else {
      EndBatchChild(b, cid, absl::CancelledError(cancel_all ? "cancelled with its study" : "cancelled"), "");
    }
  }
  return cancel_all;
}

void JobManager::MirrorBatchTasks(const std::string& id, Batch& b) {
  std::set<std::string> listed;
  for (const TaskStatus& t : b.executor.Tasks(id)) {
    listed.insert(t.task_id);
    auto o = b.open.find(t.task_id);
    if (o == b.open.end()) continue;
    const std::shared_ptr<Active> c = o->second;
    switch (t.state) {
      case TaskState::kSubmitting:
      case TaskState::kQueued:
      case TaskState::kRunning: {
        std::lock_guard lock(mu_);
        if (t.state == TaskState::kRunning) {
          StartBatchChildLocked(c, t.detail);
          if (const char* stage = StageName(t.stage)) SetStageLocked(c.get(), stage, t.fraction);
        }
        if (c->job.progress().detail() != t.detail) {
          c->job.mutable_progress()->set_detail(t.detail);
          Touch(c.get());
        }
        break;
      }
      case TaskState::kSucceeded: {
        absl::StatusOr<JobOutput> out = absl::UnknownError("not collected");
        try {
          out = b.executor.Collect(t.task_id);
        } catch (...) {
          out = StatusFromCurrentException("collecting the task's result");
        }
        if (out.ok()) {  // the last stage, done (as a local run ends)
          std::lock_guard lock(mu_);
          StartBatchChildLocked(c, t.detail);
          for (auto it = out->result.stages().rbegin(); it != out->result.stages().rend(); ++it) {
            if (const char* stage = StageName(it->stage())) {
              SetStageLocked(c.get(), stage, 1.0);
              break;
            }
          }
        }
        EndBatchChild(b, t.task_id, std::move(out), t.detail);
        break;
      }
      case TaskState::kFailed:
        EndBatchChild(b, t.task_id,
                      t.error.ok() ? absl::UnknownError(absl::StrCat(t.detail, ": the task failed")) : t.error,
                      t.detail);
        break;
      case TaskState::kCancelled:
        EndBatchChild(b, t.task_id, absl::CancelledError(t.detail), t.detail);
        break;
    }
  }
  for (const std::string& cid : b.ids) {
    if (!b.cancelled && b.open.contains(cid) && !listed.contains(cid)) {
      EndBatchChild(b, cid, absl::AbortedError("study: this child's task was dropped while it ran"), "");
    }
  }
}

absl::Status JobManager::RunChildrenAsBatch(const std::string& id, const std::shared_ptr<Active>& a,
                                            BatchExecutor& batch, const std::vector<std::string>& ids) {
  Batch b{batch, ids, {}, false};
  {
    std::lock_guard lock(mu_);
    for (const std::string& cid : ids) {
      auto it = active_.find(cid);
      if (it != active_.end()) b.open[cid] = it->second;
    }
  }
  if (absl::Status s = SubmitBatch(id, a, b); !s.ok()) return s;
  StudyCounts last;
  uint64_t seen = 0, handled = ~uint64_t{0};
  while (true) {
    if (batch.detached()) return LeftForNextStart();
    {
      std::lock_guard lock(mu_);
      if (stopping_) return LeftForNextStart();  // (shutdown sets every cancel flag)
    }
    if (CancelBatchTasks(id, a, b)) return absl::CancelledError("study: cancelled, with its child jobs");
    if (seen != handled) {  // the tasks changed: mirror them into the children
      handled = seen;
      MirrorBatchTasks(id, b);
    }
    {
      std::lock_guard lock(mu_);
      (void)StudyProgressLocked(a.get(), ids, &last);
    }
    if (b.open.empty()) return absl::OkStatus();
    // Wakes on task changes; the timeout bounds how late a cancel is seen.
    seen = batch.WaitForChange(id, seen, 100);
  }
}

}  // namespace gaga
