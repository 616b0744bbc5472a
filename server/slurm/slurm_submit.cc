// Submission (server/slurm/slurm_executor.h, "A task's life" 1 and "Shared
// stage outputs are computed once"): a request's tasks written into the
// spool, recorded, grouped by who computes which missing space, and each
// group submitted with one sbatch (sbatch_command.h).
#include <algorithm>
#include <filesystem>
#include <set>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "common/clock.h"
#include "server/slurm/sbatch_command.h"
#include "server/slurm/slurm_executor.h"
#include "server/slurm/slurm_task.h"
#include "server/spec/model_registry.h"
#include "spdlog/spdlog.h"

namespace gaga {

namespace fs = std::filesystem;

absl::Status SlurmExecutor::SubmitTasks(const std::string& owner, const std::vector<TaskRequest>& requests) {
  std::lock_guard submit(submit_mu_);
  std::vector<const TaskRequest*> fresh;
  if (absl::Status s = SelectFresh(requests, &fresh); !s.ok()) return s;
  poll_cv_.notify_all();
  if (fresh.empty()) return absl::OkStatus();

  // The spool side, without the lock: specs, the blobs the cache has, and
  // which stage outputs each task would have to compute.
  std::vector<std::vector<std::string>> missing(fresh.size());  // stage keys in neither the cache nor the spool
  if (absl::Status s = WriteTasks(fresh, &missing); !s.ok()) return s;
  std::string batch;
  if (fresh.size() > 1) {
    batch = absl::StrCat(owner.substr(0, 96), ".", NowMs() % 100000000000, ".", ++batch_counter_);
    std::vector<std::string> ids;
    for (const TaskRequest* r : fresh) ids.push_back(r->task_id);
    absl::StatusOr<fs::path> list = spool_->WriteTaskList(batch, ids);
    if (!list.ok()) return absl::UnavailableError(absl::StrCat("slurm-spool: ", list.status().message()));
  }
  absl::StatusOr<SubmitPlan> plan = RecordTasks(owner, batch, fresh, missing);
  if (!plan.ok()) return plan.status();
  return SubmitPlanned(*plan, batch);
}

absl::Status SlurmExecutor::SelectFresh(const std::vector<TaskRequest>& requests,
                                        std::vector<const TaskRequest*>* fresh) {
  std::lock_guard lock(mu_);
  if (detached_) return absl::UnavailableError("slurm: the server is stopping; not submitting");
  std::set<std::string> seen;
  for (const TaskRequest& r : requests) {
    if (absl::Status s = ValidateTaskId(r.task_id, "task_id"); !s.ok()) return s;
    if (!r.job) return absl::InvalidArgumentError(absl::StrCat("slurm: task ", r.task_id, " has no resolved job"));
    if (!seen.insert(r.task_id).second) {
      return absl::InvalidArgumentError(absl::StrCat("slurm: task ", r.task_id, " given twice"));
    }
    auto it = tasks_.find(r.task_id);
    if (it != tasks_.end()) {  // recorded before a restart: reattach
      spdlog::info("slurm: task {}: reattached to Slurm job {} ({})", r.task_id,
                   it->second->row.slurm_id.empty() ? "(none yet)" : it->second->row.slurm_id,
                   TaskStateName(it->second->state()));
      Bump(it->second->row.owner);
      continue;
    }
    fresh->push_back(&r);
  }
  poll_now_ = true;
  return absl::OkStatus();
}

absl::Status SlurmExecutor::WriteTasks(const std::vector<const TaskRequest*>& fresh,
                                       std::vector<std::vector<std::string>>* missing) {
  const ModelRegistry registry(models_);  // the server's: the job manager resolved the specs with it
  for (size_t i = 0; i < fresh.size(); ++i) {
    const TaskRequest& r = *fresh[i];
    absl::StatusOr<v1::JobSpec> written = WriteSpoolTask(*spool_, r.task_id, r.spec, *r.job, registry, cache_);
    if (!written.ok()) {
      if (written.status().code() != absl::StatusCode::kUnavailable) return written.status();
      return absl::UnavailableError(absl::StrCat("slurm-spool: ", written.status().message()));
    }
    absl::StatusOr<JobStageKeys> keys = StageKeysForJob(*r.job);
    if (!keys.ok()) return keys.status();
    for (const std::string& k : {keys->explore, keys->organize}) {
      std::error_code ec;
      if (!k.empty() && !fs::exists(spool_->BlobPath(k), ec)) (*missing)[i].push_back(k);
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<SlurmExecutor::SubmitPlan> SlurmExecutor::RecordTasks(
    const std::string& owner, const std::string& batch, const std::vector<const TaskRequest*>& fresh,
    const std::vector<std::vector<std::string>>& missing_keys) {
  // Who computes what: see the header. Groups become sbatch calls.
  SubmitPlan plan;
  std::lock_guard lock(mu_);
  std::map<std::vector<std::string>, bool> led;  // missing-key signatures with a leader in this batch
  std::vector<SlurmTaskRow> rows;
  for (size_t i = 0; i < fresh.size(); ++i) {
    auto t = std::make_shared<TaskRec>();
    t->row.task_id = fresh[i]->task_id;
    t->row.owner = owner;
    t->row.batch = batch;
    t->row.index = static_cast<int>(i);
    t->row.job_name = "gaga-" + (batch.empty() ? t->row.task_id : batch);
    t->set_state(TaskState::kSubmitting);
    const std::vector<std::string>& missing = missing_keys[i];
    std::set<std::string> deps;
    for (const std::string& k : missing) {
      auto p = producers_.find(k);
      if (p == producers_.end()) continue;
      auto pt = tasks_.find(p->second);
      if (pt != tasks_.end() && Active(pt->second->state()) && !pt->second->row.slurm_id.empty()) {
        deps.insert(pt->second->row.slurm_id);
      }
    }
    if (missing.empty()) {
      plan.free.push_back(t);
    } else if (!deps.empty()) {
      plan.dependents[std::vector<std::string>(deps.begin(), deps.end())].push_back(t);
    } else if (!led[missing]) {
      led[missing] = true;
      plan.leaders.push_back(t);
      for (const std::string& k : missing) producers_[k] = t->row.task_id;
    } else {
      plan.followers.push_back(t);
    }
    tasks_[t->row.task_id] = t;
    order_.push_back(t->row.task_id);
    rows.push_back(t->row);
  }
  Bump(owner);
  if (absl::Status s = store_->PutAll(rows); !s.ok()) {
    for (const SlurmTaskRow& row : rows) {
      tasks_.erase(row.task_id);
      order_.erase(std::remove(order_.begin(), order_.end(), row.task_id), order_.end());
    }
    return s;
  }
  return plan;
}

absl::Status SlurmExecutor::SubmitPlanned(const SubmitPlan& planned, const std::string& batch) {
  SubmitPlan plan = planned;
  absl::Status first_error;
  auto note = [&first_error](absl::Status s) {
    if (!s.ok() && first_error.ok()) first_error = s;
  };
  if (plan.followers.empty()) {
    plan.leaders.insert(plan.leaders.end(), plan.free.begin(), plan.free.end());
    plan.free.clear();
  }
  std::string leader_master;
  if (!plan.leaders.empty()) {
    note(SubmitGroup(plan.leaders, batch, {}, false));
    std::lock_guard lock(mu_);
    if (!plan.leaders.front()->row.slurm_id.empty()) leader_master = MasterId(plan.leaders.front()->row.slurm_id);
  }
  if (!plan.free.empty()) note(SubmitGroup(plan.free, batch, {}, false));
  for (const auto& [deps, group] : plan.dependents) note(SubmitGroup(group, batch, deps, false));
  if (!plan.followers.empty()) {
    note(SubmitGroup(plan.followers, batch,
                     leader_master.empty() ? std::vector<std::string>{} : std::vector<std::string>{leader_master},
                     false));
  }
  return first_error;
}

absl::Status SlurmExecutor::SubmitGroup(const std::vector<std::shared_ptr<TaskRec>>& group, const std::string& batch,
                                        const std::vector<std::string>& depends_on, bool retry) {
  if (group.empty()) return absl::OkStatus();
  SbatchJob job{group.front()->row.job_name, group.front()->row.task_id, batch, {}, depends_on};
  if (!batch.empty()) {
    for (const auto& t : group) job.indices.push_back(t->row.index);
    std::sort(job.indices.begin(), job.indices.end());
  }
  const absl::StatusOr<std::string> master = RunSbatch(settings_, SbatchCommand(settings_, *spool_, job));
  const std::vector<std::string> cancel_now = ApplySubmission(group, batch, master);
  poll_cv_.notify_all();
  if (!cancel_now.empty()) {
    std::vector<std::string> sc = {"scancel"};
    sc.insert(sc.end(), cancel_now.begin(), cancel_now.end());
    (void)RunCommand(sc, settings_.command_timeout_ms);
  }
  if (master.ok()) {
    spdlog::info("slurm: {} {} as Slurm job {}{}{}", retry ? "resubmitted" : "submitted",
                 batch.empty() ? absl::StrCat("task ", group.front()->row.task_id)
                               : absl::StrCat(group.size(), " task(s) of ", batch, " (--array=",
                                              CompactIndexList(job.indices), "%", settings_.array_limit, ")"),
                 *master, depends_on.empty() ? "" : " after ", absl::StrJoin(depends_on, ","));
  } else {
    spdlog::error("slurm: sbatch failed for {} task(s){}: {}", group.size(),
                  batch.empty() ? "" : absl::StrCat(" of ", batch), master.status().ToString());
  }
  return master.status();
}

std::vector<std::string> SlurmExecutor::ApplySubmission(const std::vector<std::shared_ptr<TaskRec>>& group,
                                                        const std::string& batch,
                                                        const absl::StatusOr<std::string>& master) {
  std::vector<std::string> cancel_now;
  std::lock_guard lock(mu_);
  for (const auto& t : group) {
    if (!master.ok()) {
      t->set_state(TaskState::kFailed);
      t->error = master.status();
      t->row.reason = std::string(master.status().message());
      ForgetProducer(t->row.task_id);
    } else {
      t->row.slurm_id = batch.empty() ? *master : absl::StrCat(*master, "_", t->row.index);
      t->row.attempts += 1;
      t->orphan = false;
      t->lost_since = 0;
      t->pending_reason.clear();
      t->node.clear();
      if (t->state() == TaskState::kCancelled) {
        cancel_now.push_back(t->row.slurm_id);  // cancelled while sbatch ran
      } else {
        t->set_state(TaskState::kQueued);
      }
    }
    (void)Persist(*t);
    Bump(t->row.owner);
  }
  if (master.ok()) ++sbatch_count_;
  poll_now_ = true;
  return cancel_now;
}

}  // namespace gaga
