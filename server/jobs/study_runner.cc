// JobManager's study jobs (see server/jobs/job_manager.h and server/spec/study.h): the
// parent, on a thread of its own, creates its children as ordinary job
// records, has them run (queued on the worker pool, or as one batch of a
// batch executor such as Slurm's one sbatch --array: server/jobs/study_batch.cc),
// follows their progress, and builds the table from their stored results.
#include <chrono>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "server/run/exception_status.h"
#include "server/jobs/job_manager.h"
#include "server/spec/job_options.h"
#include "server/spec/study.h"
#include "common/clock.h"
#include "spdlog/spdlog.h"

namespace gaga {
namespace {

std::string ErrorText(const v1::Job& job) {
  if (job.state() == v1::FAILED) return absl::StrCat(job.error().code(), ": ", job.error().message());
  return v1::JobState_Name(job.state());
}

}  // namespace

void JobManager::CancelChildrenLocked(const std::string& parent_id) {
  std::vector<std::string> pending;
  for (auto& [cid, c] : active_) {
    if (c->job.parent_id() != parent_id) continue;
    c->cancel = true;
    if (c->job.state() == v1::PENDING) pending.push_back(cid);
  }
  for (const std::string& cid : pending) {
    auto it = active_.find(cid);
    std::shared_ptr<Active> c = it->second;
    UnqueueLocked(cid);
    c->job.set_state(v1::CANCELLED);
    c->job.set_end_time_ms(NowMs());
    if (absl::Status s = Persist(c->job); !s.ok()) spdlog::error("could not record child {}: {}", cid, s.ToString());
    active_.erase(it);
    Touch(c.get());
  }
}

void JobManager::AbandonStudyChildren(const std::string& id, const absl::Status& why) {
  BatchExecutor* batch = executor_->batch();
  std::vector<std::pair<std::string, std::shared_ptr<Active>>> open;
  {
    std::lock_guard lock(mu_);
    CancelChildrenLocked(id);  // on the workers: they end CANCELLED by themselves
    if (!batch) return;
    for (const auto& [cid, c] : active_)
      if (c->job.parent_id() == id) open.emplace_back(cid, c);
  }
  // A batch's children are followed only by their parent: end them here.
  (void)batch->Cancel(id, {});
  const absl::Status ended = absl::AbortedError(absl::StrCat("its study failed: ", why.message()));
  for (const auto& child : open) {
    const std::string cid = child.first;  // a variable, not a binding: the lambda captures it (clang 14)
    RecordOutcome(cid, child.second, ended, false, [batch, cid] { batch->ReleaseTask(cid); });
  }
}

absl::Status JobManager::DeleteStudyChildren(const std::string& id) {
  absl::StatusOr<std::optional<JobRow>> row = store_->Get(id);
  if (!row.ok()) return row.status();
  if (!*row) return absl::OkStatus();
  v1::Job job;
  if (!job.ParseFromString((*row)->job) || !IsStudySpec(job.spec())) return absl::OkStatus();
  absl::StatusOr<StudyPlan> plan = PlanStudy(job.spec(), options_.models, /*validate_children=*/false);
  if (!plan.ok()) return absl::OkStatus();
  std::vector<std::string> ids;
  for (size_t i = 0; i < plan->children.size(); ++i) ids.push_back(StudyChildId(id, static_cast<int>(i)));
  {
    std::lock_guard lock(mu_);
    for (const std::string& cid : ids) {
      if (active_.contains(cid)) {
        return absl::FailedPreconditionError(
            absl::StrCat("job '", id, "': its child job '", cid, "' has not ended; cancel the study first"));
      }
    }
  }
  for (const std::string& cid : ids) {
    if (absl::StatusOr<bool> d = store_->Delete(cid); !d.ok()) return d.status();
  }
  return absl::OkStatus();
}

JobManager::StudyCounts JobManager::StudyProgressLocked(Active* a, const std::vector<std::string>& ids,
                                                       StudyCounts* last) {
  // A child is done once its record is written (it has left active_).
  const int n = static_cast<int>(ids.size());
  StudyCounts now{0, 0, 0};
  double sum = 0;
  for (const std::string& cid : ids) {
    auto it = active_.find(cid);
    if (it == active_.end()) {
      if (unrecorded_.contains(cid)) {
        sum += 1;  // ended; its outcome waits for the database
      } else {
        ++now.done;
      }
      continue;
    }
    const v1::Job& cj = it->second->job;
    if (cj.state() == v1::RUNNING) {
      ++now.running;
      sum += cj.progress().fraction();
    } else if (cj.state() != v1::PENDING) {
      sum += 1;  // ended; its record is being written
    }
  }
  now.fraction = n > 0 ? (now.done + sum) / n : 1.0;
  if (now.done != last->done || now.running != last->running || now.fraction - last->fraction >= 0.002) {
    *last = now;
    v1::Progress* p = a->job.mutable_progress();
    p->set_stage("study");
    p->set_fraction(std::min(now.fraction, 0.999));
    const double elapsed = SteadySeconds() - a->started;
    p->set_eta_seconds(now.fraction > 0.01 ? elapsed / now.fraction * (1 - now.fraction) : 0.0);
    p->set_detail(absl::StrCat(now.done, " of ", n, " child jobs done, ", now.running, " running"));
    Touch(a);
  }
  return now;
}

absl::Status JobManager::RunChildrenOnWorkers(const std::string& id, const std::shared_ptr<Active>& a,
                                              const std::vector<std::string>& ids) {
  // The workers run the children from the queue; the parent follows them,
  // woken by their changes (every Touch), with a bound on how late it sees a
  // drain or a write fault that changes nothing of theirs.
  const int n = static_cast<int>(ids.size());
  StudyCounts last;
  std::unique_lock lock(mu_);
  while (true) {
    if (a->cancel) {
      if (stopping_) return absl::CancelledError("study: interrupted by shutdown");
      CancelChildrenLocked(id);
      bool running = false;
      for (const std::string& cid : ids) running |= active_.contains(cid);
      if (!running) return absl::CancelledError("study: cancelled, with its child jobs");
    } else {
      const StudyCounts counts = StudyProgressLocked(a.get(), ids, &last);
      if (counts.done == n) return absl::OkStatus();
      if (draining_ && counts.running == 0) {
        // The drain starts no new job: the study stops here (PENDING) and resumes on the next start.
        return absl::UnavailableError("study: interrupted by the drain");
      }
    }
    change_cv_.wait_for(lock, std::chrono::milliseconds(250));
  }
}

absl::Status JobManager::CreateStudyChildren(const std::string& id, const std::shared_ptr<Active>& a,
                                             const StudyPlan& plan, bool batch, std::vector<std::string>* ids) {
  int priority = 0;
  {
    std::lock_guard lock(mu_);
    priority = a->job.priority();
  }
  const int n = static_cast<int>(plan.children.size());
  ids->assign(n, "");
  int created = 0;
  for (int i = 0; i < n; ++i) {
    (*ids)[i] = StudyChildId(id, i);
    if (a->cancel) break;
    absl::StatusOr<std::optional<JobRow>> row = store_->Get((*ids)[i]);
    if (!row.ok()) return row.status();
    if (*row) continue;  // made before a restart: kept as it is (finished children do not run again)
    v1::Job child;
    child.set_id((*ids)[i]);
    child.set_name("jobs/" + (*ids)[i]);
    child.set_state(v1::PENDING);
    *child.mutable_spec() = plan.children[i].spec;
    child.set_priority(priority);
    child.set_model(plan.children[i].spec.model());
    child.set_create_time_ms(NowMs());
    child.set_parent_id(id);
    JobRow r{child.id(), 0, "", child.state(), child.model(), child.priority(), child.SerializeAsString()};
    const absl::Status inserted = store_->Insert(&r);
    NoteWrite(inserted);
    if (!inserted.ok()) return inserted;
    ++created;
    std::lock_guard lock(mu_);
    if (stopping_) continue;  // the record is PENDING: the next start runs it
    auto c = std::make_shared<Active>(child, r.seq);
    active_[child.id()] = c;
    if (batch) continue;  // submitted with its siblings, not queued on the workers
    QueueLocked(child.id(), priority, r.seq, /*study=*/false);
  }
  spdlog::info("study: {} child jobs ({} sweep points x {} repeats), {} created now", n, plan.points.size(),
               plan.repeats, created);
  return absl::OkStatus();
}

absl::StatusOr<JobOutput> JobManager::StudyTable(const std::string& id, const StudyPlan& plan,
                                                 const std::vector<std::string>& ids, const std::string& model) {
  const int n = static_cast<int>(ids.size());
  std::vector<StudyChildOutcome> outcomes(n);
  int succeeded = 0;
  std::string first_error;
  for (int i = 0; i < n; ++i) {
    StudyChildOutcome& o = outcomes[i];
    o.id = ids[i];
    absl::StatusOr<std::optional<JobRow>> row = store_->Get(ids[i]);
    if (!row.ok()) return row.status();
    v1::Job cj;
    if (!*row || !cj.ParseFromString((**row).job)) {
      o.error = "NOT_FOUND: the child job was deleted";
    } else if (cj.state() == v1::SUCCEEDED) {
      absl::StatusOr<std::optional<std::string>> bytes = store_->Result(ids[i]);
      if (!bytes.ok()) return bytes.status();
      o.succeeded = *bytes && o.result.ParseFromString(**bytes);
      if (!o.succeeded) o.error = "DATA_LOSS: the stored result is unreadable";
    } else {
      o.error = ErrorText(cj);
    }
    succeeded += o.succeeded;
    if (!o.succeeded && first_error.empty()) first_error = absl::StrCat(ids[i], ": ", o.error);
  }
  if (succeeded == 0) {
    return absl::FailedPreconditionError(
        absl::StrCat("study: none of its ", n, " child jobs succeeded; the first: ", first_error));
  }
  std::vector<std::string> fields;
  for (const v1::SweepAxis& ax : plan.axes) fields.push_back(ax.field());
  const std::string title =
      absl::StrCat("Study ", id, ": ", fields.empty() ? "repeats" : absl::StrJoin(fields, " x "), " (",
                   absl::StrJoin(plan.models, ", "), "; ", plan.repeats, " repeats)");
  StudyOutput so = BuildStudyOutput(plan, outcomes, title);
  JobOutput out;
  out.result = std::move(so.result);
  out.result.set_model(model);
  out.exports = std::move(so.exports);
  spdlog::info("study: table of {} rows from {} of {} child jobs", plan.points.size(), succeeded, n);
  return out;
}

absl::StatusOr<JobOutput> JobManager::RunStudy(const std::string& id, const std::shared_ptr<Active>& a) {
  v1::JobSpec spec;
  std::string model;
  {
    std::lock_guard lock(mu_);
    spec = a->job.spec();
    model = a->job.model();
    a->log.SetStage("study");
    a->job.mutable_progress()->set_stage("study");
    a->job.mutable_progress()->set_detail("creating the child jobs");
    Touch(a.get());
  }
  absl::StatusOr<StudyPlan> plan = PlanStudy(spec, options_.models, /*validate_children=*/false);
  if (!plan.ok()) return plan.status();
  BatchExecutor* batch = executor_->batch();
  std::vector<std::string> ids;
  if (absl::Status s = CreateStudyChildren(id, a, *plan, batch != nullptr, &ids); !s.ok()) return s;
  if (absl::Status s = batch ? RunChildrenAsBatch(id, a, *batch, ids) : RunChildrenOnWorkers(id, a, ids); !s.ok()) {
    return s;
  }
  return StudyTable(id, *plan, ids, model);
}

}  // namespace gaga
