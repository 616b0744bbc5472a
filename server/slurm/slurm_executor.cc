// The executor glue (server/slurm/slurm_executor.h): Create, reattaching
// the recorded tasks at start, the task records, cancel, release and the
// status reads. Submission is in slurm_submit.cc, the poller in
// slurm_poll.cc, Run and Collect in slurm_run.cc.
#include "server/slurm/slurm_executor.h"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <filesystem>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "gaga/v1/service.pb.h"
#include "server/slurm/slurm_task.h"
#include "spdlog/spdlog.h"

namespace gaga {

namespace fs = std::filesystem;

SlurmExecutor::SlurmExecutor(SlurmSettings settings, Spool spool, std::unique_ptr<SlurmTaskStore> store,
                             StageStore* cache, JobStore* jobs, ModelStore* models)
    : settings_(std::move(settings)),
      spool_(std::move(spool)),
      store_(std::move(store)),
      cache_(cache),
      jobs_(jobs),
      models_(models) {}

absl::StatusOr<std::unique_ptr<SlurmExecutor>> SlurmExecutor::Create(const SlurmSettings& settings,
                                                                     const std::string& db_path, StageStore* cache,
                                                                     JobStore* jobs, ModelStore* models) {
  if (absl::Status s = ValidateSlurmSettings(settings); !s.ok()) return s;
  for (const char* cmd : {"sbatch", "squeue", "scancel", "scontrol"}) {
    if (!FindInPath(cmd)) {
      return absl::FailedPreconditionError(absl::StrCat(
          "executor: slurm needs the Slurm command '", cmd,
          "' and it is not in PATH (install Slurm's client commands, e.g. Debian's slurm-client, or use executor = "
          "local)"));
    }
  }
  absl::StatusOr<Spool> spool = Spool::Open(settings.spool, "slurm-spool");
  if (!spool.ok()) return spool.status();
  if (::access(settings.worker.c_str(), X_OK) != 0) {
    spdlog::warn("slurm-worker: '{}' is not an executable on this host; it must be one on the compute nodes",
                 settings.worker);
  }
  auto store = SlurmTaskStore::Open(db_path);
  if (!store.ok()) return store.status();
  std::unique_ptr<SlurmExecutor> e(
      new SlurmExecutor(settings, *std::move(spool), *std::move(store), cache, jobs, models));
  // sbatch --test-only checks the partition, account, time limit and CPUs
  // against the cluster without submitting anything.
  std::vector<std::string> test = {"sbatch", "--test-only"};
  for (std::string& a : CommonSbatchArgs(settings)) test.push_back(std::move(a));
  test.push_back("--wrap=true");
  absl::StatusOr<CommandResult> r = RunCommand(test, settings.command_timeout_ms);
  if (!r.ok()) return absl::FailedPreconditionError(absl::StrCat("executor slurm: ", r.status().message()));
  if (r->exit_code != 0) return SbatchError(settings, *r);
  if (absl::Status s = e->Load(); !s.ok()) return s;
  e->poller_ = std::thread([p = e.get()] { p->PollLoop(); });
  spdlog::info("slurm: executor ready (partition '{}', account '{}', time {}, {} CPUs per task, array limit {}, "
               "{} retries, spool {}, worker {}, {} task(s) reattached)",
               settings.partition, settings.account, settings.time_limit, settings.cpus_per_task,
               settings.array_limit, settings.retries, e->spool_->root().string(), settings.worker, e->tasks_.size());
  return e;
}

SlurmExecutor::~SlurmExecutor() {
  Detach();
  {
    std::lock_guard lock(mu_);
    stopping_ = true;
  }
  poll_cv_.notify_all();
  if (poller_.joinable()) poller_.join();
}

absl::Status SlurmExecutor::Load() {
  absl::StatusOr<std::vector<SlurmTaskRow>> rows = store_->All();
  if (!rows.ok()) return rows.status();
  for (SlurmTaskRow& row : *rows) {
    if (jobs_) {
      absl::StatusOr<std::optional<JobRow>> job = jobs_->Get(row.owner);
      if (job.ok() && (!job->has_value() || ((*job)->state != v1::JobState::PENDING && (*job)->state != v1::JobState::RUNNING))) {
        // Its job ended (its outcome was recorded just before a crash) or is gone.
        (void)store_->Delete(row.task_id);
        std::error_code ec;
        if (static_cast<TaskState>(row.state) != TaskState::kFailed)
          fs::remove_all(spool_->TaskDir(row.task_id), ec);
        continue;
      }
    }
    auto t = std::make_shared<TaskRec>();
    t->row = row;
    if (t->state() == TaskState::kFailed) {
      // The job's own error when the task left one, else the Slurm failure.
      absl::StatusOr<std::optional<TaskOutcome>> o = spool_->ReadOutcome(row.task_id);
      t->error = o.ok() && o->has_value() && !(*o)->succeeded ? absl::Status((*o)->code, (*o)->message)
                                                               : absl::UnavailableError(row.reason);
    }
    if (t->state() == TaskState::kCancelled) t->error = absl::CancelledError("cancelled");
    if (t->state() == TaskState::kSubmitting && row.slurm_id.empty()) FindByName(*t);
    tasks_[row.task_id] = t;
    order_.push_back(row.task_id);
    ++versions_[row.owner];
  }
  return absl::OkStatus();
}

void SlurmExecutor::FindByName(TaskRec& t) {
  // The server stopped between recording the task and sbatch returning:
  // find the Slurm job by its name, or submit it.
  const SlurmTaskRow& row = t.row;
  absl::StatusOr<CommandResult> q =
      RunCommand({"squeue", "-h", "-r", "-t", "all", "--name=" + row.job_name, "-o", "%i|%T|%r|%N"},
                 settings_.command_timeout_ms);
  std::string best;
  if (q.ok() && q->exit_code == 0) {
    for (const auto& [id, entry] : ParseSqueue(q->out)) {
      const bool match = row.batch.empty() ? id.find('_') == std::string::npos
                                           : id.size() > 1 && id.substr(id.find('_') + 1) == std::to_string(row.index);
      if (match && (best.empty() || std::strtoll(MasterId(id).c_str(), nullptr, 10) >
                                        std::strtoll(MasterId(best).c_str(), nullptr, 10))) {
        best = id;
      }
    }
  }
  if (!best.empty()) {
    t.row.slurm_id = best;
    t.row.attempts += 1;
    t.set_state(TaskState::kQueued);
    (void)store_->Put(t.row);
    spdlog::info("slurm: task {}: found Slurm job {} by its name {}", row.task_id, best, row.job_name);
  } else {
    t.orphan = true;
  }
}

absl::Status SlurmExecutor::Persist(const TaskRec& t) {
  absl::Status s = store_->Put(t.row);
  if (!s.ok()) spdlog::error("slurm: task {}: cannot record its state: {}", t.row.task_id, s.ToString());
  return s;
}

void SlurmExecutor::Bump(const std::string& owner) {
  ++versions_[owner];
  changed_.notify_all();
}

void SlurmExecutor::ForgetProducer(const std::string& task_id) {
  for (auto it = producers_.begin(); it != producers_.end();)
    it = it->second == task_id ? producers_.erase(it) : std::next(it);
}

std::string SlurmExecutor::Describe(const TaskRec& t) {
  const std::string attempt =
      t.row.attempts > 1 ? absl::StrCat(", attempt ", t.row.attempts, " of ", settings_.retries + 1) : "";
  switch (t.state()) {
    case TaskState::kSubmitting:
      return t.row.attempts > 0 ? "submitting to Slurm again" : "submitting to Slurm";
    case TaskState::kQueued:
      return absl::StrCat("Slurm job ", t.row.slurm_id, " pending",
                          t.pending_reason.empty() || t.pending_reason == "None" ? "" : " (" + t.pending_reason + ")",
                          attempt);
    case TaskState::kRunning:
      return absl::StrCat("Slurm job ", t.row.slurm_id, " running", t.node.empty() ? "" : " on " + t.node, attempt);
    default:
      return absl::StrCat("Slurm job ", t.row.slurm_id, " ", absl::AsciiStrToLower(TaskStateName(t.state())));
  }
}

absl::Status SlurmExecutor::Cancel(const std::string& owner, const std::vector<std::string>& task_ids) {
  std::vector<std::string> ids;
  {
    std::lock_guard lock(mu_);
    for (const std::string& id : order_) {
      const auto& t = tasks_.at(id);
      if (t->row.owner != owner || !Active(t->state())) continue;
      if (!task_ids.empty() && std::find(task_ids.begin(), task_ids.end(), id) == task_ids.end()) continue;
      if (!t->row.slurm_id.empty()) ids.push_back(t->row.slurm_id);
      t->set_state(TaskState::kCancelled);
      t->error = absl::CancelledError("cancelled");
      ForgetProducer(id);
      (void)Persist(*t);
    }
    Bump(owner);
  }
  if (ids.empty()) return absl::OkStatus();
  std::vector<std::string> sc = {"scancel"};
  sc.insert(sc.end(), ids.begin(), ids.end());
  absl::StatusOr<CommandResult> r = RunCommand(sc, settings_.command_timeout_ms);
  if (!r.ok() || r->exit_code != 0) {
    const std::string why = r.ok() ? TrimOutput(r->err) : std::string(r.status().message());
    spdlog::warn("slurm: scancel {}: {}", absl::StrJoin(ids, " "), why);
    if (!r.ok() || ControllerDown(why)) {
      std::lock_guard lock(mu_);
      rescancel_.insert(rescancel_.end(), ids.begin(), ids.end());
      return absl::UnavailableError(absl::StrCat("slurm: scancel failed (retried): ", why));
    }
  }
  spdlog::info("slurm: cancelled Slurm job(s) {} of {}", absl::StrJoin(ids, " "), owner);
  return absl::OkStatus();
}

void SlurmExecutor::Release(const std::string& owner, bool cancel) {
  {
    std::lock_guard lock(mu_);
    releases_.push_back({owner, "", cancel});
    poll_now_ = true;
  }
  poll_cv_.notify_all();
}

void SlurmExecutor::ReleaseTask(const std::string& task_id) {
  {
    std::lock_guard lock(mu_);
    releases_.push_back({"", task_id, false});
    poll_now_ = true;
  }
  poll_cv_.notify_all();
}

void SlurmExecutor::DoRelease(const std::string& owner, const std::string& task_id, bool cancel) {
  if (cancel && !owner.empty()) (void)Cancel(owner);
  std::vector<std::pair<std::string, TaskState>> dropped;
  {
    std::lock_guard lock(mu_);
    for (auto it = order_.begin(); it != order_.end();) {
      const auto& t = tasks_.at(*it);
      const bool match = owner.empty() ? t->row.task_id == task_id : t->row.owner == owner;
      if (!match) {
        ++it;
        continue;
      }
      dropped.emplace_back(t->row.task_id, t->state());
      ForgetProducer(t->row.task_id);
      const std::string own = t->row.owner;
      tasks_.erase(*it);
      it = order_.erase(it);
      Bump(own);
    }
  }
  for (const auto& [id, state] : dropped) {
    (void)store_->Delete(id);
    // A failed task's directory stays for inspection (its Slurm log is there).
    if (state != TaskState::kFailed) {
      std::error_code ec;
      fs::remove_all(spool_->TaskDir(id), ec);
    }
  }
}

void SlurmExecutor::Detach() {
  std::lock_guard lock(mu_);
  detached_ = true;
  changed_.notify_all();
}

std::vector<TaskStatus> SlurmExecutor::Tasks(const std::string& owner) {
  std::vector<TaskStatus> out;
  std::lock_guard lock(mu_);
  for (const std::string& id : order_) {
    const TaskRec& t = *tasks_.at(id);
    if (t.row.owner != owner) continue;
    TaskStatus s;
    s.task_id = id;
    s.owner = owner;
    s.state = t.state();
    s.scheduler_id = t.row.slurm_id;
    s.attempts = t.row.attempts;
    s.reason = t.state() == TaskState::kQueued ? t.pending_reason : t.row.reason;
    s.node = t.node;
    s.stage = t.stage;
    s.fraction = t.fraction;
    s.error = t.error;
    s.detail = Describe(t);
    out.push_back(std::move(s));
  }
  return out;
}

absl::StatusOr<TaskStatus> SlurmExecutor::Task(const std::string& task_id) {
  std::string owner;
  {
    std::lock_guard lock(mu_);
    auto it = tasks_.find(task_id);
    if (it == tasks_.end()) return absl::NotFoundError(absl::StrCat("slurm: no task '", task_id, "'"));
    owner = it->second->row.owner;
  }
  for (TaskStatus& s : Tasks(owner))
    if (s.task_id == task_id) return s;
  return absl::NotFoundError(absl::StrCat("slurm: no task '", task_id, "'"));
}

uint64_t SlurmExecutor::WaitForChange(const std::string& owner, uint64_t seen, int timeout_ms) {
  std::unique_lock lock(mu_);
  changed_.wait_for(lock, std::chrono::milliseconds(timeout_ms),
                    [&] { return versions_[owner] != seen || detached_; });
  return versions_[owner];
}

bool SlurmExecutor::detached() {
  std::lock_guard lock(mu_);
  return detached_;
}

int SlurmExecutor::sbatch_count() {
  std::lock_guard lock(mu_);
  return sbatch_count_;
}

int SlurmExecutor::collected_count() {
  std::lock_guard lock(mu_);
  return collected_count_;
}

}  // namespace gaga
