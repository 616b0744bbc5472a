// The poller (server/slurm/slurm_executor.h, "A task's life" 2 and 3): one
// squeue a poll interval for every queued or running task, the outcomes and
// progress of those Slurm no longer shows pending, the Slurm states mapped
// onto task states, and the tasks lost without an outcome submitted again
// or failed with Slurm's account of their end.
#include <chrono>
#include <filesystem>
#include <set>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "common/clock.h"
#include "server/jobs/job_log.h"
#include "server/slurm/sbatch_command.h"
#include "server/slurm/slurm_executor.h"
#include "server/slurm/slurm_task.h"
#include "server/slurm/task_files.h"
#include "spdlog/spdlog.h"

namespace gaga {
namespace {

// One squeue for the Slurm jobs `masters`: true with their entries, also when
// Slurm knows none of them any more; false when squeue failed (warned about
// at most once a minute).
bool ListSqueue(const std::set<std::string>& masters, int timeout_ms, std::map<std::string, SqueueEntry>* entries) {
  absl::StatusOr<CommandResult> q = RunCommand(
      {"squeue", "-h", "-r", "-t", "all", "-j", absl::StrJoin(masters, ","), "-o", "%i|%T|%r|%N"}, timeout_ms);
  if (q.ok() && q->exit_code == 0) {
    *entries = ParseSqueue(q->out);
    return true;
  }
  if (q.ok() && ContainsNoCase(q->err, "Invalid job id")) return true;  // none of them is known any more
  static double last_warning = 0;
  if (SteadySeconds() - last_warning > 60) {
    last_warning = SteadySeconds();
    spdlog::warn("slurm: squeue failed ({}); watching outcomes only",
                 q.ok() ? TrimOutput(q->err) : std::string(q.status().message()));
  }
  return false;
}

// By batch ("\1id" for single tasks): the groups one sbatch each submits again.
template <typename TaskPtr>
std::map<std::string, std::vector<TaskPtr>> ByBatch(const std::vector<TaskPtr>& tasks) {
  std::map<std::string, std::vector<TaskPtr>> by_batch;
  for (const TaskPtr& t : tasks) by_batch[t->row.batch.empty() ? "\x01" + t->row.task_id : t->row.batch].push_back(t);
  return by_batch;
}

}  // namespace

void SlurmExecutor::PollLoop() {
  while (true) {
    {
      std::unique_lock lock(mu_);
      poll_cv_.wait_for(lock, std::chrono::milliseconds(settings_.poll_ms), [&] { return stopping_ || poll_now_; });
      if (stopping_) return;
      poll_now_ = false;
    }
    PollOnce();
  }
}

void SlurmExecutor::PollOnce() {
  ServiceRequests();
  std::vector<std::shared_ptr<TaskRec>> orphans;
  std::vector<PollSnap> snaps;
  {
    std::lock_guard lock(mu_);
    if (detached_) return;
    for (const std::string& id : order_) {
      const auto& t = tasks_.at(id);
      if (t->orphan && t->state() == TaskState::kSubmitting) orphans.push_back(t);
      if ((t->state() == TaskState::kQueued || t->state() == TaskState::kRunning) &&
          !t->row.slurm_id.empty()) {
        snaps.push_back({t, t->row.slurm_id});
      }
    }
  }
  if (!orphans.empty()) ResubmitOrphans(orphans);
  if (snaps.empty()) return;

  // One squeue for every task.
  std::set<std::string> masters;
  for (const PollSnap& s : snaps) masters.insert(MasterId(s.slurm_id));
  std::map<std::string, SqueueEntry> entries;
  const bool listed = ListSqueue(masters, settings_.command_timeout_ms, &entries);
  const std::vector<PollSeen> seen = ReadTaskFiles(snaps, listed, entries);
  std::vector<std::shared_ptr<TaskRec>> lost = ApplyPoll(snaps, seen, listed);
  if (!lost.empty()) Reap(std::move(lost));
}

void SlurmExecutor::ServiceRequests() {
  std::deque<PendingRelease> releases;
  std::vector<std::string> rescancel;
  {
    std::lock_guard lock(mu_);
    releases.swap(releases_);
    rescancel.swap(rescancel_);
  }
  for (const PendingRelease& r : releases) DoRelease(r.owner, r.task_id, r.cancel);
  if (rescancel.empty()) return;
  std::vector<std::string> sc = {"scancel"};
  sc.insert(sc.end(), rescancel.begin(), rescancel.end());
  absl::StatusOr<CommandResult> r = RunCommand(sc, settings_.command_timeout_ms);
  if (!r.ok() || (r->exit_code != 0 && ControllerDown(r->err))) {
    std::lock_guard lock(mu_);
    rescancel_.insert(rescancel_.end(), rescancel.begin(), rescancel.end());
  }
}

void SlurmExecutor::ResubmitOrphans(const std::vector<std::shared_ptr<TaskRec>>& orphans) {
  std::lock_guard submit(submit_mu_);
  for (const auto& [key, group] : ByBatch(orphans)) {
    (void)SubmitGroup(group, group.front()->row.batch, {}, true);
  }
}

std::vector<SlurmExecutor::PollSeen> SlurmExecutor::ReadTaskFiles(
    const std::vector<PollSnap>& snaps, bool listed, const std::map<std::string, SqueueEntry>& entries) {
  std::vector<PollSeen> seen(snaps.size());
  for (size_t i = 0; i < snaps.size(); ++i) {
    auto e = entries.find(snaps[i].slurm_id);
    seen[i].entry = e == entries.end() ? nullptr : &e->second;
    const bool pending = seen[i].entry && seen[i].entry->state == "PENDING";
    if (!listed || !pending) {
      absl::StatusOr<std::optional<TaskOutcome>> o = spool_->ReadOutcome(snaps[i].t->row.task_id);
      if (!o.ok()) {
        spdlog::warn("slurm: task {}: {}", snaps[i].t->row.task_id, o.status().ToString());
      } else {
        seen[i].outcome = *std::move(o);
      }
    }
    if (!seen[i].outcome && !pending) {
      seen[i].has_progress = ReadProgress(spool_->TaskDir(snaps[i].t->row.task_id) / "progress.json",
                                          &seen[i].stage, &seen[i].fraction);
    }
  }
  return seen;
}

std::vector<std::shared_ptr<SlurmExecutor::TaskRec>> SlurmExecutor::ApplyPoll(const std::vector<PollSnap>& snaps,
                                                                              const std::vector<PollSeen>& seen,
                                                                              bool listed) {
  std::vector<std::shared_ptr<TaskRec>> lost;
  std::lock_guard lock(mu_);
  const double now = SteadySeconds();
  for (size_t i = 0; i < snaps.size(); ++i) {
    TaskRec& t = *snaps[i].t;
    if (t.row.slurm_id != snaps[i].slurm_id || !Active(t.state()) || !tasks_.contains(t.row.task_id)) continue;
    bool changed = false;
    if (seen[i].outcome) {
      ApplyOutcome(t, *seen[i].outcome);
      changed = true;
    } else if (listed) {
      bool is_lost = false;
      changed = ApplySqueue(t, seen[i], now, &is_lost);
      if (is_lost) lost.push_back(snaps[i].t);
    }
    if (changed) Bump(t.row.owner);
  }
  return lost;
}

void SlurmExecutor::ApplyOutcome(TaskRec& t, const TaskOutcome& outcome) {
  t.set_state(outcome.succeeded ? TaskState::kSucceeded : TaskState::kFailed);
  if (!outcome.succeeded) t.error = absl::Status(outcome.code, outcome.message);
  if (!outcome.succeeded) t.row.reason = outcome.message;  // else keep why an earlier attempt was lost
  t.node = outcome.host;
  ForgetProducer(t.row.task_id);
  (void)Persist(t);
  JobLogContext ctx(t.row.task_id);
  ScopedJobLog scope(&ctx);
  spdlog::info("slurm: task {}: Slurm job {} {} on {} in {:.2f} s", t.row.task_id, t.row.slurm_id,
               outcome.succeeded ? "succeeded" : "failed", outcome.host, outcome.seconds);
}

bool SlurmExecutor::ApplySqueue(TaskRec& t, const PollSeen& s, double now, bool* lost) {
  bool changed = false;
  if (s.entry && !IsTerminalSlurmState(s.entry->state)) {
    const TaskState next = s.entry->state == "PENDING" ? TaskState::kQueued : TaskState::kRunning;
    if (next != t.state()) {
      t.set_state(next);
      (void)Persist(t);
      changed = true;
    }
    if (t.pending_reason != s.entry->reason || t.node != s.entry->node) changed = true;
    t.pending_reason = next == TaskState::kQueued ? s.entry->reason : "";
    t.node = s.entry->node;
    t.lost_since = 0;
  } else if (t.lost_since == 0) {
    t.lost_since = now;
    t.lost_what = s.entry ? absl::StrCat(s.entry->state, " (reason ", s.entry->reason, ")")
                          : std::string("no longer known to Slurm");
  } else if (now - t.lost_since >= settings_.lost_grace_seconds) {
    *lost = true;
  }
  if (s.has_progress && (s.stage != t.stage || s.fraction != t.fraction)) {
    t.stage = s.stage;
    t.fraction = s.fraction;
    changed = true;
  }
  return changed;
}

std::string SlurmExecutor::LossDetail(const TaskRec& t) {
  // Why it ended: scontrol knows a job for MinJobAge after its end.
  std::string slurm_id, batch, what;
  int index = 0;
  {
    std::lock_guard lock(mu_);
    slurm_id = t.row.slurm_id;
    batch = t.row.batch;
    index = t.row.index;
    what = t.lost_what;
  }
  std::string detail = absl::StrCat("Slurm job ", slurm_id, " ended ", what);
  absl::StatusOr<CommandResult> sc = RunCommand({"scontrol", "show", "job", slurm_id}, settings_.command_timeout_ms);
  const std::map<std::string, std::string> f =
      sc.ok() && sc->exit_code == 0 ? ParseScontrolFields(sc->out) : std::map<std::string, std::string>{};
  if (f.contains("JobState")) {  // ("Job 12_3 not found" exits 0 too)
    auto get = [&f](const char* k) { return f.contains(k) ? f.at(k) : std::string("?"); };
    detail = absl::StrCat("Slurm job ", slurm_id, " ended ", get("JobState"), " (reason ", get("Reason"),
                          ", exit code ", get("ExitCode"), ", node ", get("NodeList"), ")");
    const std::string exit = get("ExitCode").substr(0, get("ExitCode").find(':'));
    if (exit == "126" || exit == "127") {
      absl::StrAppend(&detail, "; the worker binary (slurm-worker = '", settings_.worker,
                      "') could not be run on the node");
    }
  }
  const std::filesystem::path log = SlurmLogPath(*spool_, t.row.task_id, batch, MasterId(slurm_id), index);
  const std::string tail = LogTail(log, 3);
  if (!tail.empty()) absl::StrAppend(&detail, "; its log ", log.string(), " ends: ", tail);
  absl::StrAppend(&detail, "; without an outcome");
  return detail;
}

void SlurmExecutor::Reap(std::vector<std::shared_ptr<TaskRec>> lost) {
  std::vector<std::pair<std::shared_ptr<TaskRec>, std::string>> why;
  for (const auto& t : lost) why.emplace_back(t, LossDetail(*t));
  std::vector<std::shared_ptr<TaskRec>> again;
  {
    std::lock_guard lock(mu_);
    for (auto& [t, detail] : why) {
      if (!Active(t->state()) || !tasks_.contains(t->row.task_id)) continue;
      ForgetProducer(t->row.task_id);
      JobLogContext ctx(t->row.task_id);
      ScopedJobLog scope(&ctx);
      t->row.reason = detail;
      t->lost_since = 0;
      if (t->row.attempts <= settings_.retries) {
        spdlog::warn("slurm: task {}: {}; submitting it again (attempt {} of {})", t->row.task_id, detail,
                     t->row.attempts + 1, settings_.retries + 1);
        t->set_state(TaskState::kSubmitting);
        again.push_back(t);
      } else {
        t->set_state(TaskState::kFailed);
        t->error = absl::UnavailableError(absl::StrCat(detail, "; gave up after ", t->row.attempts, " attempt(s) (",
                                                       "slurm-retries = ", settings_.retries, ")"));
        t->row.reason = std::string(t->error.message());
        spdlog::error("slurm: task {}: {}", t->row.task_id, t->row.reason);
      }
      (void)Persist(*t);
      Bump(t->row.owner);
    }
  }
  if (again.empty()) return;
  std::lock_guard submit(submit_mu_);
  for (const auto& [key, group] : ByBatch(again)) {
    (void)SubmitGroup(group, group.front()->row.batch, {}, true);
  }
}

}  // namespace gaga
