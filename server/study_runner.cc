// JobManager's study jobs (see server/job_manager.h and server/study.h): the
// parent creates its children as ordinary job records, runs its own queued
// children on its worker while the other workers take them too, follows
// their progress, and builds the table from their stored results.
#include <chrono>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "server/job_manager.h"
#include "server/study.h"
#include "spdlog/spdlog.h"

namespace gaga {
namespace {

int64_t NowMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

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
    for (auto q = queue_.begin(); q != queue_.end(); ++q) {
      if (q->second == cid) {
        queue_.erase(q);
        break;
      }
    }
    c->job.set_state(v1::CANCELLED);
    c->job.set_end_time_ms(NowMs());
    if (absl::Status s = Persist(c->job); !s.ok()) spdlog::error("could not record child {}: {}", cid, s.ToString());
    active_.erase(it);
    Touch(c.get());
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

absl::StatusOr<JobOutput> JobManager::RunStudy(const std::string& id, const std::shared_ptr<Active>& a) {
  v1::JobSpec spec;
  int priority = 0;
  std::string model;
  {
    std::lock_guard lock(mu_);
    spec = a->job.spec();
    priority = a->job.priority();
    model = a->job.model();
    a->log.SetStage("study");
    a->job.mutable_progress()->set_stage("study");
    a->job.mutable_progress()->set_detail("creating the child jobs");
    Touch(a.get());
  }
  absl::StatusOr<StudyPlan> plan = PlanStudy(spec, options_.models, /*validate_children=*/false);
  if (!plan.ok()) return plan.status();
  const int n = static_cast<int>(plan->children.size());
  std::vector<std::string> ids(n);
  int created = 0;
  for (int i = 0; i < n; ++i) {
    ids[i] = StudyChildId(id, i);
    if (a->cancel) break;
    absl::StatusOr<std::optional<JobRow>> row = store_->Get(ids[i]);
    if (!row.ok()) return row.status();
    if (*row) continue;  // made before a restart: kept as it is (finished children do not run again)
    v1::Job child;
    child.set_id(ids[i]);
    child.set_name("jobs/" + ids[i]);
    child.set_state(v1::PENDING);
    *child.mutable_spec() = plan->children[i].spec;
    child.set_priority(priority);
    child.set_model(plan->children[i].spec.model());
    child.set_create_time_ms(NowMs());
    child.set_parent_id(id);
    JobRow r{child.id(), 0, "", child.state(), child.model(), child.priority(), child.SerializeAsString()};
    if (absl::Status s = store_->Insert(&r); !s.ok()) return s;
    ++created;
    std::lock_guard lock(mu_);
    if (stopping_) continue;  // the record is PENDING: the next start runs it
    auto c = std::make_shared<Active>(child);
    active_[child.id()] = c;
    queue_[{-priority, r.seq}] = child.id();
    work_cv_.notify_one();
  }
  spdlog::info("study: {} child jobs ({} sweep points x {} repeats), {} created now", n, plan->points.size(),
               plan->repeats, created);

  int last_done = -1;
  double last_fraction = -1;
  while (true) {
    std::string next;
    {
      std::unique_lock lock(mu_);
      if (a->cancel) {
        if (stopping_) return absl::CancelledError("study: interrupted by shutdown");
        CancelChildrenLocked(id);
        bool running = false;
        for (const std::string& cid : ids) running |= active_.contains(cid);
        if (!running) return absl::CancelledError("study: cancelled, with its child jobs");
        change_cv_.wait_for(lock, std::chrono::milliseconds(50));
        continue;
      }
      // A child is done once its record is written (it has left active_).
      int done = 0, running = 0;
      double sum = 0;
      for (const std::string& cid : ids) {
        auto it = active_.find(cid);
        if (it == active_.end()) {
          ++done;
          continue;
        }
        const v1::Job& cj = it->second->job;
        if (cj.state() == v1::RUNNING) {
          ++running;
          sum += cj.progress().fraction();
        } else if (cj.state() != v1::PENDING) {
          sum += 1;  // ended; its record is being written
        }
      }
      const double fraction = n > 0 ? (done + sum) / n : 1.0;
      if (done != last_done || fraction - last_fraction >= 0.002) {
        last_done = done;
        last_fraction = fraction;
        v1::Progress* p = a->job.mutable_progress();
        p->set_stage("study");
        p->set_fraction(std::min(fraction, 0.999));
        const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count() -
                               a->started;
        p->set_eta_seconds(fraction > 0.01 ? elapsed / fraction * (1 - fraction) : 0.0);
        p->set_detail(absl::StrCat(done, " of ", n, " child jobs done, ", running, " running"));
        Touch(a.get());
      }
      if (done == n) break;
      if (draining_ && running == 0) {
        // The drain starts no new job: the study stops here (PENDING) and resumes on the next start.
        return absl::UnavailableError("study: interrupted by the drain");
      }
      if (!draining_ && !stopping_) {
        for (auto q = queue_.begin(); q != queue_.end(); ++q) {
          auto c = active_.find(q->second);
          if (c != active_.end() && c->second->job.parent_id() == id) {
            next = q->second;
            queue_.erase(q);
            break;
          }
        }
      }
      if (next.empty()) change_cv_.wait_for(lock, std::chrono::milliseconds(250));
    }
    if (!next.empty()) RunOne(next);  // one of this study's children, on this worker
  }

  // The table, from the children's stored records and results.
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
  for (const v1::SweepAxis& ax : plan->axes) fields.push_back(ax.field());
  const std::string title =
      absl::StrCat("Study ", id, ": ", fields.empty() ? "repeats" : absl::StrJoin(fields, " x "), " (",
                   absl::StrJoin(plan->models, ", "), "; ", plan->repeats, " repeats)");
  StudyOutput so = BuildStudyOutput(*plan, outcomes, title);
  JobOutput out;
  out.result = std::move(so.result);
  out.result.set_model(model);
  out.exports = std::move(so.exports);
  spdlog::info("study: table of {} rows from {} of {} child jobs", plan->points.size(), succeeded, n);
  return out;
}

}  // namespace gaga
