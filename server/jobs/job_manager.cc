#include "server/jobs/job_manager.h"

#include <chrono>
#include <cmath>
#include <random>
#include <set>
#include <span>

#include "absl/strings/str_cat.h"
#include "server/run/exception_status.h"
#include "server/spec/job_options.h"
#include "server/run/job_runner.h"
#include "server/spec/job_spec.h"
#include "server/jobs/provenance_service.h"
#include "server/spec/study.h"
#include "common/clock.h"
#include "common/violation.h"
#include "spdlog/spdlog.h"

namespace gaga {
namespace {

std::string NewJobId() {
  static std::mutex mu;
  static std::mt19937_64 rng{std::random_device{}()};
  std::lock_guard lock(mu);
  static const char* kHex = "0123456789abcdef";
  std::string id;
  for (uint64_t v = rng(), i = 0; i < 16; ++i, v >>= 4) id.push_back(kHex[v & 15]);
  return id;
}

// Where each stage sits in the job's overall fraction.
struct StageSpan {
  const char* stage;
  double begin, weight;
};
constexpr StageSpan kSpans[] = {
    {"explore", 0.0, 0.15}, {"organize", 0.15, 0.25}, {"find_path", 0.40, 0.55}, {"refine", 0.95, 0.0},
    {"animate", 0.95, 0.05}};
// A quadrupedal job: both pairs' spaces, the trunk constraint, Find Quad Path.
constexpr StageSpan kQuadSpans[] = {{"explore", 0.0, 0.03},         {"explore_fore", 0.03, 0.07},
                                    {"organize", 0.10, 0.03},       {"organize_fore", 0.13, 0.07},
                                    {"explore_trunk", 0.20, 0.0},   {"trunk_constraint", 0.20, 0.35},
                                    {"find_path", 0.55, 0.43},      {"animate", 0.98, 0.02}};

absl::StatusOr<v1::Job> ParseJob(const JobRow& row) {
  v1::Job job;
  if (!job.ParseFromString(row.job)) return absl::DataLossError(absl::StrCat("jobs: record ", row.id, " is unreadable"));
  return job;
}

constexpr char kStoppedTwice[] =
    "the server stopped twice while running this job; not run again, since the job may be what stops it (a "
    "stage that exhausts memory, say): check its spec and model, and submit it again to retry";

}  // namespace

absl::StatusOr<std::unique_ptr<JobManager>> JobManager::Create(JobStore* store, StageCache* cache,
                                                               const JobManagerOptions& options) {
  std::unique_ptr<JobManager> m(new JobManager(store, cache, options));
  if (m->options_.workers <= 0) m->options_.workers = std::max(1u, std::thread::hardware_concurrency());
  m->cpu_ = std::make_unique<internal::CpuBudget>(m->options_.workers);
  m->writable_ = store->write_fault().ok();
  // Recovery: jobs a crash left pending or running run again.
  absl::StatusOr<std::vector<JobRow>> rows = store->WithStates({v1::PENDING, v1::RUNNING});
  if (!rows.ok()) return rows.status();
  std::vector<v1::Job> jobs;
  std::set<std::string> recovered;
  for (const JobRow& row : *rows) {
    absl::StatusOr<v1::Job> job = ParseJob(row);
    if (!job.ok()) return job.status();
    recovered.insert(job->id());
    jobs.push_back(*std::move(job));
  }
  std::lock_guard lock(m->mu_);  // (no other thread yet; Persist requires it)
  for (size_t i = 0; i < rows->size(); ++i) {
    const JobRow& row = (*rows)[i];
    v1::Job* job = &jobs[i];
    JobLogContext log(row.id);
    ScopedJobLog scope(&log);
    if (row.state == v1::RUNNING && row.attempts >= kMaxInterruptedRuns && !IsStudySpec(job->spec())) {
      // It was running each time the server died: do not run it again.
      job->set_state(v1::FAILED);
      job->mutable_progress()->clear_detail();
      job->set_end_time_ms(NowMs());
      job->mutable_error()->set_code(absl::StatusCodeToString(absl::StatusCode::kInternal));
      job->mutable_error()->set_message(kStoppedTwice);
      spdlog::error("recovered after restart: {} ({} runs started, none ended)", kStoppedTwice, row.attempts);
      if (absl::Status s = m->Persist(*job); !s.ok()) {
        if (m->writable_) return s;
        auto o = std::make_shared<Outcome>();
        o->job = *job;
        o->why = s;
        m->unrecorded_[row.id] = o;
      }
      continue;
    }
    job->set_state(v1::PENDING);
    job->clear_progress();
    job->clear_stages();
    job->set_start_time_ms(0);
    // A disk that takes no writes does not stop the start: the jobs wait
    // queued until it does (Submit is refused meanwhile).
    if (absl::Status s = m->Persist(*job); !s.ok() && m->writable_) return s;
    auto a = std::make_shared<Active>(*job, row.seq);
    m->active_[row.id] = a;
    if (m->executor_->batch() && !job->parent_id().empty() && recovered.contains(job->parent_id())) {
      // Its study submits it with its siblings as one batch (server/jobs/study_runner.cc).
      spdlog::info("recovered after restart; its study {} resumes it", job->parent_id());
      continue;
    }
    m->QueueLocked(row.id, row.priority, row.seq, IsStudySpec(job->spec()));
    if (row.state == v1::RUNNING && row.attempts > 0 && !IsStudySpec(job->spec())) {
      spdlog::warn("recovered after restart: the server stopped while running it ({} of {} such runs); queued again",
                   row.attempts, kMaxInterruptedRuns);
    } else {
      spdlog::info("recovered after restart; queued again");
    }
  }
  if (!m->writable_) {
    spdlog::error("the database takes no writes ({}); serving reads, not admitting or starting jobs until it does",
                  m->WriteFaultLocked().ToString());
  }
  return m;
}

JobManager::~JobManager() { Shutdown(); }

void JobManager::Start() {
  std::lock_guard lock(mu_);
  // Standby workers start queued jobs on the cores that waiting jobs lend
  // (an executor that runs jobs in process; a remote one lends none). A
  // waiting job costs a blocked thread and little memory (what it shares
  // with the job it waits for), so several may wait per core.
  const int threads = options_.workers * (executor_->runs_in_process() ? kThreadsPerCore : 1);
  for (int i = 0; i < threads; ++i) workers_.emplace_back([this] { WorkerLoop(); });
  if (!parent_loop_.joinable()) parent_loop_ = std::thread([this] { ParentLoop(); });
  if (!writer_.joinable()) writer_ = std::thread([this] { WriterLoop(); });
}

void JobManager::QueueLocked(const std::string& id, int priority, int64_t seq, bool study) {
  (study ? study_queue_ : queue_)[{-priority, seq}] = id;
  work_cv_.notify_all();
}

int JobManager::PendingSubmittedLocked() const {
  int n = 0;
  for (const auto& [id, a] : active_) n += IsStudySpec(a->job.spec());  // open studies, pending or running
  for (const auto& [key, id] : queue_) {
    const auto it = active_.find(id);
    n += it == active_.end() || it->second->job.parent_id().empty();
  }
  return n;
}

bool JobManager::UnqueueLocked(const std::string& id) {
  for (auto* q : {&queue_, &study_queue_}) {
    for (auto it = q->begin(); it != q->end(); ++it) {
      if (it->second == id) {
        q->erase(it);
        return true;
      }
    }
  }
  return false;
}

int JobManager::Drain(double grace_seconds) {
  std::unique_lock lock(mu_);
  draining_ = true;
  change_cv_.wait_for(lock, std::chrono::duration<double>(std::max(0.0, grace_seconds)),
                      [&] { return running_ == 0; });
  return running_;
}

void JobManager::Shutdown() {
  {
    std::lock_guard lock(mu_);
    if (stopping_ && workers_.empty()) return;
    stopping_ = true;
    stopped_ = true;
  }
  cpu_->Interrupt();  // standby workers waiting for a core
  // Before the cancel flags: a remote job interrupted by shutdown is left
  // running (and reattached at the next start), not cancelled.
  executor_->Detach();
  {
    std::lock_guard lock(mu_);
    for (auto& [id, a] : active_) a->cancel = true;
  }
  cpu_->Interrupt();  // jobs waiting to take their core back see their cancel
  work_cv_.notify_all();
  change_cv_.notify_all();
  for (std::thread& t : workers_) t.join();
  workers_.clear();
  // The study parents (interrupted by the cancel flags).
  if (parent_loop_.joinable()) parent_loop_.join();
  for (auto& [tid, t] : parents_) t.join();
  parents_.clear();
  ended_parents_.clear();
  // Then the writer's last pass over outcomes still not stored.
  {
    std::lock_guard lock(mu_);
    writer_stop_ = true;
  }
  writer_cv_.notify_all();
  if (writer_.joinable()) writer_.join();
}

absl::Status JobManager::Persist(const v1::Job& job) {
  absl::Status s = store_->Update(job.id(), job.state(), job.SerializeAsString());
  NoteWriteLocked(s);
  return s;
}

void JobManager::NoteWrite(const absl::Status& s) {
  std::lock_guard lock(mu_);
  NoteWriteLocked(s);
}

void JobManager::NoteWriteLocked(const absl::Status& s) {
  const bool was = writable_;
  writable_ = store_->write_fault().ok();
  if (was && !writable_) {
    spdlog::error("the database takes no writes ({}); not admitting or starting jobs until a write succeeds",
                  store_->write_fault().ToString());
  } else if (!was && writable_) {
    spdlog::info("the database takes writes again; admitting and starting jobs");
    work_cv_.notify_all();
  }
  if (!writable_ || (s.ok() && !unrecorded_.empty())) {
    writer_kick_ = writable_;  // a write worked: retry the outcomes now
    writer_cv_.notify_all();
  }
}

absl::Status JobManager::WriteFaultLocked() const {
  absl::Status fault = store_->write_fault();
  if (!fault.ok()) return fault;
  return absl::UnavailableError("the database takes no writes");
}

JobManagerHealth JobManager::Health() {
  std::lock_guard lock(mu_);
  JobManagerHealth h;
  h.unrecorded_outcomes = static_cast<int>(unrecorded_.size());
  if (stopping_ || draining_) {
    h.accepting_work = false;
    h.reason = absl::UnavailableError("the server is shutting down; not admitting jobs");
  } else if (!writable_) {
    h.accepting_work = false;
    h.reason = WriteFaultLocked();
  }
  return h;
}

void JobManager::Touch(Active* a) {
  ++a->version;
  change_cv_.notify_all();
}

absl::StatusOr<v1::Job> JobManager::Submit(const v1::SubmitJobRequest& request) {
  std::vector<v1::FieldViolation> violations;
  if (request.request_id().size() > 128) violations.push_back(Violation("request_id", "must be at most 128 characters"));
  if (request.priority() < -10 || request.priority() > 10) {
    violations.push_back(Violation("priority", "must be in [-10, 10]"));
  }
  if (!violations.empty()) return InvalidArgumentWithViolations(violations);
  if (!request.request_id().empty()) {
    absl::StatusOr<std::optional<JobRow>> existing = store_->FindByRequestId(request.request_id());
    if (!existing.ok()) return existing.status();
    if (*existing) return Get((*existing)->id);
  }
  if (IsStudySpec(request.spec())) {  // a study: its plan validates every sweep point (server/spec/study.h)
    if (absl::StatusOr<StudyPlan> plan = PlanStudy(request.spec(), options_.models, true, options_.job_limits);
        !plan.ok()) {
      return plan.status();
    }
  } else if (absl::StatusOr<ResolvedJob> resolved =
                 ResolveJobSpec(request.spec(), /*allow_model_paths=*/false, options_.models, options_.job_limits);
             !resolved.ok()) {
    return resolved.status();
  }

  std::lock_guard lock(mu_);
  if (stopping_ || draining_) return absl::UnavailableError("the server is shutting down; not admitting jobs");
  if (!writable_) return WriteFaultLocked();  // it could not be recorded
  if (PendingSubmittedLocked() >= options_.max_queue) {
    return absl::ResourceExhaustedError(
        absl::StrCat("the job queue is full (", options_.max_queue, " pending jobs); retry later"));
  }
  v1::Job job;
  job.set_id(NewJobId());
  job.set_name("jobs/" + job.id());
  job.set_state(v1::PENDING);
  *job.mutable_spec() = request.spec();
  job.set_request_id(request.request_id());
  job.set_priority(request.priority());
  job.set_reproduce_of(request.reproduce_of());
  job.set_model(request.spec().model());
  if (IsStudySpec(request.spec())) {
    job.set_model(request.spec().models_size() ? request.spec().models(0) : request.spec().base().model());
  }
  job.set_create_time_ms(NowMs());
  JobRow row{job.id(), 0, job.request_id(), job.state(), job.model(), job.priority(), job.SerializeAsString()};
  const absl::Status inserted = store_->Insert(&row);
  NoteWriteLocked(inserted);
  if (absl::Status s = inserted; !s.ok()) {
    if (s.code() == absl::StatusCode::kAlreadyExists) {  // a concurrent submit with the same request_id won
      absl::StatusOr<std::optional<JobRow>> existing = store_->FindByRequestId(request.request_id());
      if (existing.ok() && *existing) {
        absl::StatusOr<v1::Job> j = ParseJob(**existing);
        if (j.ok()) return j;
      }
    }
    return s;
  }
  auto a = std::make_shared<Active>(job, row.seq);
  active_[job.id()] = a;
  QueueLocked(job.id(), job.priority(), row.seq, IsStudySpec(job.spec()));
  ScopedJobLog scope(&a->log);
  spdlog::info("submitted: model {}, priority {}", job.model(), job.priority());
  return job;
}

bool JobManager::NextJob(std::string* id) {
  while (true) {
    {
      std::unique_lock lock(mu_);
      work_cv_.wait(lock, [&] { return stopping_ || (!draining_ && writable_ && !queue_.empty()); });
      if (stopping_) return false;
    }
    // A core first (without mu_: it may take until a running job ends or
    // lends its core), then the job at the head of the queue, if any is left.
    if (!cpu_->Acquire(internal::CpuBudget::Turn::kStart, [this] { return stopped_.load(); })) return false;
    std::lock_guard lock(mu_);
    if (stopping_ || draining_ || !writable_ || queue_.empty()) {
      cpu_->Release();
      if (stopping_) return false;
      continue;
    }
    *id = queue_.begin()->second;
    queue_.erase(queue_.begin());
    ++running_;
    return true;
  }
}

void JobManager::WorkerLoop() {
  std::string id;
  while (NextJob(&id)) {
    {
      JobCore core(cpu_.get());  // the core NextJob took, given back at the job's end
      RunOneGuarded(id, &core);
    }
    {
      std::lock_guard lock(mu_);
      --running_;
    }
    change_cv_.notify_all();
  }
}

void JobManager::ParentLoop() {
  std::unique_lock lock(mu_);
  while (true) {
    work_cv_.wait(lock, [&] {
      return stopping_ || !ended_parents_.empty() || (!draining_ && writable_ && !study_queue_.empty());
    });
    std::vector<std::thread::id> ended;
    ended.swap(ended_parents_);
    for (const std::thread::id& tid : ended) {
      auto it = parents_.find(tid);
      if (it == parents_.end()) continue;
      std::thread t = std::move(it->second);
      parents_.erase(it);
      lock.unlock();
      t.join();
      lock.lock();
    }
    if (stopping_) return;
    if (draining_ || !writable_ || study_queue_.empty()) continue;
    const std::string id = study_queue_.begin()->second;
    study_queue_.erase(study_queue_.begin());
    ++running_;
    // The parent's thread; it tells this loop to join it once it ended.
    std::thread t([this, id] {
      RunOneGuarded(id, nullptr);
      std::lock_guard done(mu_);
      --running_;
      ended_parents_.push_back(std::this_thread::get_id());
      work_cv_.notify_all();
      change_cv_.notify_all();
    });
    parents_[t.get_id()] = std::move(t);
  }
}

void JobManager::RunOneGuarded(const std::string& id, JobCore* core) {
  absl::Status escaped;
  try {
    RunOne(id, core);
    return;
  } catch (...) {
    escaped = StatusFromCurrentException("job manager");
  }
  {
    JobLogContext log(id);
    ScopedJobLog scope(&log);
    spdlog::error("{}", escaped.ToString());
  }
  std::shared_ptr<Active> a;
  {
    std::lock_guard lock(mu_);
    auto it = active_.find(id);
    if (it == active_.end() || it->second->job.state() != v1::RUNNING) return;
    a = it->second;
  }
  try {
    RecordOutcome(id, a, escaped, IsStudySpec(a->job.spec()), [this, id] { executor_->Release(id, false); });
  } catch (...) {
    JobLogContext log(id);
    ScopedJobLog scope(&log);
    spdlog::error("could not record its failure: {}", StatusFromCurrentException("job manager").ToString());
  }
}

bool JobManager::StartLocked(const std::string& id, const std::shared_ptr<Active>& a) {
  // The start is stored before the job runs, with an attempt when its
  // stages run in this process (a job that kills the server is counted).
  const bool study = IsStudySpec(a->job.spec());
  const bool count = executor_->runs_in_process() && !study;
  v1::Job running = a->job;
  running.set_state(v1::RUNNING);
  running.set_start_time_ms(NowMs());
  running.mutable_progress()->set_stage("explore");
  const absl::Status started = store_->Update(id, v1::RUNNING, running.SerializeAsString(),
                                              count ? JobStore::Attempt::kStarted : JobStore::Attempt::kKeep);
  NoteWriteLocked(started);
  ScopedJobLog start_scope(&a->log);
  if (!started.ok() && !writable_) {  // the disk takes no writes: back to the queue until it does
    QueueLocked(id, a->job.priority(), a->seq, study);
    spdlog::warn("not started: its start could not be recorded ({})", started.ToString());
    return false;
  }
  if (!started.ok()) spdlog::warn("its start was not recorded: {}", started.ToString());
  a->counted = count && started.ok();
  a->log.SetStage("explore");
  a->job = std::move(running);
  a->job.clear_stages();
  a->started = a->stage_started = SteadySeconds();
  Touch(a.get());
  return true;
}

void JobManager::RunOne(const std::string& id, JobCore* core) {
  std::shared_ptr<Active> a;
  v1::JobSpec spec;
  {
    std::lock_guard lock(mu_);
    auto it = active_.find(id);
    if (it == active_.end()) return;
    a = it->second;
    spec = a->job.spec();
    if (!StartLocked(id, a)) return;
  }
  ScopedJobLog scope(&a->log);
  spdlog::info("running");
  const bool study = IsStudySpec(spec);
  absl::StatusOr<JobOutput> out = absl::UnknownError("not run");
  // No exception from the stages, the resolution or a study's table leaves
  // here: the job fails with its status.
  try {
    absl::StatusOr<ResolvedJob> resolved =
        study ? absl::StatusOr<ResolvedJob>(ResolvedJob()) : ResolveJobSpec(spec, false, options_.models, options_.job_limits);
    if (study) {
      out = RunStudy(id, a);  // server/jobs/study_runner.cc
    } else if (!resolved.ok()) {
      out = resolved.status();
    } else {
      ExecutionRequest opts;
      opts.job_id = id;
      opts.spec = spec;
      opts.job = &*resolved;
      opts.threads = options_.threads_per_job;
      opts.core = core;
      opts.cancelled = &a->cancel;
      opts.on_detail = [this, a](const std::string& detail) {
        std::lock_guard lock(mu_);
        a->job.mutable_progress()->set_detail(detail);
        Touch(a.get());
      };
      opts.on_stage = [this, a](const char* stage, double f) {
        std::lock_guard lock(mu_);
        SetStageLocked(a.get(), stage, f);
      };
      out = executor_->Run(opts);
      if (out.ok()) RecordReproduction(*this, id, &*out);  // a reproduce job's comparison (server/jobs/provenance_service.h)
    }
  } catch (...) {
    out = StatusFromCurrentException(study ? "study" : "job");
    spdlog::error("{}", out.status().ToString());
    if (study) AbandonStudyChildren(id, out.status());
  }
  RecordOutcome(id, a, std::move(out), study, [this, id] { executor_->Release(id, /*cancel=*/false); });
}

const char* JobManager::StageName(std::string_view stage) {
  for (const auto& spans : {std::span<const StageSpan>(kSpans), std::span<const StageSpan>(kQuadSpans)}) {
    for (const StageSpan& s : spans)
      if (std::string_view(s.stage) == stage) return s.stage;
  }
  return nullptr;
}

void JobManager::SetStageLocked(Active* a, const char* stage, double f) {
  double begin = 0, weight = 0;
  const bool quad = a->job.spec().has_quad();
  for (const StageSpan& s : quad ? std::span<const StageSpan>(kQuadSpans) : std::span<const StageSpan>(kSpans)) {
    if (std::string_view(s.stage) == stage) begin = s.begin, weight = s.weight;
  }
  // Rounded to a millionth: the end of one stage (begin + weight) then equals
  // the next stage's begin exactly, so the fraction never steps back by an ulp.
  const double fraction = std::round((begin + weight * std::clamp(f, 0.0, 1.0)) * 1e6) / 1e6;
  v1::Progress* p = a->job.mutable_progress();
  if (p->stage() == stage && fraction - p->fraction() < 0.005) return;  // rate limit
  if (p->stage() != stage) {
    EndStageLocked(a, &a->job);
    a->stage_started = SteadySeconds();
    a->log.SetStage(stage);
    ScopedJobLog stage_scope(&a->log);  // the callback may run on a stage's worker thread
    spdlog::info("stage started");
    p->clear_detail();
  }
  p->set_stage(stage);
  p->set_fraction(fraction);
  const double elapsed = SteadySeconds() - a->started;
  p->set_eta_seconds(fraction > 0.01 ? elapsed / fraction * (1 - fraction) : 0.0);
  Touch(a);
}

void JobManager::EndStageLocked(Active* a, v1::Job* job) {
  if (a->job.progress().stage().empty() || a->started == 0) return;
  v1::StageTiming* t = job->add_stages();
  t->set_stage(a->job.progress().stage());
  t->set_seconds(SteadySeconds() - (a->stage_started > 0 ? a->stage_started : a->started));
}

void JobManager::RecordOutcome(const std::string& id, const std::shared_ptr<Active>& a,
                               absl::StatusOr<JobOutput> out, bool study, std::function<void()> on_stored) {
  ScopedJobLog scope(&a->log);
  // The outcome. CANCELLED and FAILED are published at once, so a cancel
  // takes effect for readers even while SQLite is busy with another job's
  // large cache write; SUCCEEDED only once its result is stored (or held in
  // memory when it cannot be), so a reader never sees a SUCCEEDED job
  // without one. The record is written without mu_.
  v1::Job job;
  bool requeue = false;
  auto o = std::make_shared<Outcome>();
  {
    std::lock_guard lock(mu_);
    job = a->job;
    if (out.ok()) {
      job.set_state(v1::SUCCEEDED);
      job.mutable_stages()->CopyFrom(out->result.stages());
      job.mutable_progress()->set_fraction(1.0);
      job.mutable_progress()->set_eta_seconds(0);
      job.mutable_progress()->clear_detail();
    } else if ((out.status().code() == absl::StatusCode::kCancelled && stopping_) ||
               (study && draining_ && out.status().code() == absl::StatusCode::kUnavailable)) {
      // Interrupted by shutdown (or a study by the drain): leave it PENDING so
      // the next start runs it, with this run's attempt handed back.
      requeue = true;
      job.set_state(v1::PENDING);
      job.clear_progress();
      job.clear_stages();
      job.set_start_time_ms(0);
      if (a->counted) o->attempt = JobStore::Attempt::kReturned;
    } else if (out.status().code() == absl::StatusCode::kCancelled) {
      job.set_state(v1::CANCELLED);
      job.mutable_progress()->clear_detail();
      if (!study) EndStageLocked(a.get(), &job);
    } else {
      job.set_state(v1::FAILED);
      if (!study) EndStageLocked(a.get(), &job);
      job.mutable_progress()->clear_detail();
      v1::JobError* e = job.mutable_error();
      e->set_code(absl::StatusCodeToString(out.status().code()));
      e->set_message(std::string(out.status().message()));
      for (const v1::FieldViolation& v : ViolationsFromStatus(out.status())) *e->add_field_violations() = v;
    }
    if (!requeue) job.set_end_time_ms(NowMs());
    if (!out.ok() && !requeue) {
      a->job = job;
      Touch(a.get());
    }
  }
  o->job = job;
  o->succeeded = out.ok();
  if (out.ok()) {
    o->result = out->result.SerializeAsString();
    o->exports = std::move(out->exports);
  }
  if (!requeue) o->on_stored = std::move(on_stored);
  // A write the disk refuses is retried a few times, then held for the writer.
  absl::Status persisted = WriteOutcome(id, *o);
  double delay = options_.outcome_retry_seconds;
  for (int i = 0; i < options_.outcome_retries && !persisted.ok(); ++i, delay *= 2) {
    spdlog::warn("could not record the outcome ({}); retrying in {:.1f} s", persisted.ToString(), delay);
    std::this_thread::sleep_for(std::chrono::duration<double>(delay));
    persisted = WriteOutcome(id, *o);
  }
  NoteWrite(persisted);
  a->log.SetStage(requeue ? "pending" : "done");
  if (requeue) {
    spdlog::info("interrupted by shutdown; requeued for the next start");
  } else if (out.ok()) {
    spdlog::info("{}", v1::JobState_Name(job.state()));
  } else {
    spdlog::info("{}: {}", v1::JobState_Name(job.state()), out.status().ToString());
  }
  if (!persisted.ok()) {
    o->why = persisted;
    if (requeue) {
      spdlog::error("could not record its return to the queue ({}); the next start runs it again",
                    persisted.ToString());
    } else {
      spdlog::error("could not record the outcome ({}); it is kept in memory and stored when the database takes "
                    "writes again", persisted.ToString());
    }
  }
  {
    std::lock_guard lock(mu_);
    a->job = persisted.ok() || requeue ? job : Unstored(*o);
    active_.erase(id);
    if (!persisted.ok() && !requeue) {
      unrecorded_[id] = o;
      writer_cv_.notify_all();
    }
    Touch(a.get());
  }
  if (persisted.ok() && o->on_stored) o->on_stored();
}

absl::Status JobManager::WriteOutcome(const std::string& id, const Outcome& o) {
  const std::string serialized = o.job.SerializeAsString();
  return o.succeeded ? store_->Finish(id, o.job.state(), serialized, o.result, o.exports)
                     : store_->Update(id, o.job.state(), serialized, o.attempt);
}

v1::Job JobManager::Unstored(const Outcome& o) {
  v1::Job job = o.job;
  job.mutable_progress()->set_detail(
      absl::StrCat("ended, but its outcome is not stored yet (", o.why.message(),
                   "); it is kept in memory and stored when the database takes writes again"));
  return job;
}

void JobManager::WriterLoop() {
  double delay = 0.5;
  std::unique_lock lock(mu_);
  while (true) {
    if (!writer_stop_ && writable_ && unrecorded_.empty()) {
      writer_cv_.wait(lock, [&] { return writer_stop_ || !writable_ || !unrecorded_.empty(); });
      delay = 0.5;
      continue;
    }
    if (!writer_stop_) {
      writer_cv_.wait_for(lock, std::chrono::duration<double>(delay), [&] { return writer_stop_ || writer_kick_; });
    }
    writer_kick_ = false;
    const bool last = writer_stop_;
    lock.unlock();
    const bool progress = RetryWrites();
    lock.lock();
    if (last) {
      for (const auto& [id, o] : unrecorded_) {
        JobLogContext log(id);
        ScopedJobLog scope(&log);
        spdlog::error("its outcome ({}) could not be stored before the server stopped ({}); the next start runs it "
                      "again", v1::JobState_Name(o->job.state()), o->why.ToString());
      }
      return;
    }
    delay = progress ? 0.5 : std::min(delay * 2, options_.max_retry_seconds);
  }
}

bool JobManager::RetryWrites() {
  std::vector<std::pair<std::string, std::shared_ptr<Outcome>>> pending;
  {
    std::lock_guard lock(mu_);
    pending.assign(unrecorded_.begin(), unrecorded_.end());
    if (pending.empty() && writable_) return true;
  }
  if (pending.empty()) {
    if (store_->read_only()) return false;  // no write can work on this connection
    const absl::Status probe = store_->Probe();
    NoteWrite(probe);
    return probe.ok();
  }
  bool progress = false;
  for (const auto& [id, o] : pending) {
    const absl::Status s = WriteOutcome(id, *o);
    NoteWrite(s);
    if (!s.ok()) {
      std::lock_guard lock(mu_);
      o->why = s;
      break;
    }
    progress = true;
    {
      std::lock_guard lock(mu_);
      unrecorded_.erase(id);
    }
    JobLogContext log(id);
    ScopedJobLog scope(&log);
    spdlog::info("its outcome ({}) is stored now", v1::JobState_Name(o->job.state()));
    if (o->on_stored) o->on_stored();
  }
  return progress;
}

absl::StatusOr<v1::Job> JobManager::Get(const std::string& id) {
  {
    std::lock_guard lock(mu_);
    auto it = active_.find(id);
    if (it != active_.end()) return it->second->job;
    auto u = unrecorded_.find(id);
    if (u != unrecorded_.end()) return Unstored(*u->second);
  }
  absl::StatusOr<std::optional<JobRow>> row = store_->Get(id);
  if (!row.ok()) return row.status();
  if (!*row) return absl::NotFoundError(absl::StrCat("job '", id, "' not found"));
  return ParseJob(**row);
}

absl::StatusOr<v1::ListJobsResponse> JobManager::List(const v1::ListJobsRequest& request) {
  std::vector<v1::FieldViolation> violations;
  const int size = request.page_size() == 0 ? 50 : request.page_size();
  if (size < 1 || size > 1000) violations.push_back(Violation("page_size", "must be in [1, 1000]"));
  int64_t before = 0;
  if (!request.page_token().empty()) {
    char* end = nullptr;
    before = std::strtoll(request.page_token().c_str(), &end, 10);
    if (*end != '\0' || before <= 0) violations.push_back(Violation("page_token", "is not a token from this server"));
  }
  if (!violations.empty()) return InvalidArgumentWithViolations(violations);
  absl::StatusOr<std::vector<JobRow>> rows = store_->List(before, size + 1, request.state(), request.model());
  if (!rows.ok()) return rows.status();
  v1::ListJobsResponse resp;
  std::lock_guard lock(mu_);
  for (int i = 0; i < static_cast<int>(rows->size()) && i < size; ++i) {
    const JobRow& row = (*rows)[i];
    auto it = active_.find(row.id);
    auto u = unrecorded_.find(row.id);
    if (it != active_.end()) {
      *resp.add_jobs() = it->second->job;
    } else if (u != unrecorded_.end()) {
      *resp.add_jobs() = Unstored(*u->second);
    } else {
      absl::StatusOr<v1::Job> job = ParseJob(row);
      if (!job.ok()) return job.status();
      *resp.add_jobs() = *job;
    }
  }
  if (static_cast<int>(rows->size()) > size) resp.set_next_page_token(std::to_string((*rows)[size - 1].seq));
  return resp;
}

absl::StatusOr<v1::Job> JobManager::Cancel(const std::string& id) {
  std::lock_guard lock(mu_);
  auto it = active_.find(id);
  if (it == active_.end()) {
    absl::StatusOr<std::optional<JobRow>> row = store_->Get(id);
    if (!row.ok()) return row.status();
    if (!*row) return absl::NotFoundError(absl::StrCat("job '", id, "' not found"));
    return absl::FailedPreconditionError(absl::StrCat("job '", id, "' has already ended"));
  }
  std::shared_ptr<Active> a = it->second;
  if (a->job.state() != v1::PENDING && a->job.state() != v1::RUNNING) {  // ended; its record is being written
    return absl::FailedPreconditionError(absl::StrCat("job '", id, "' has already ended"));
  }
  a->cancel = true;
  cpu_->Interrupt();  // a job waiting to take its core back sees its cancel
  if (IsStudySpec(a->job.spec())) CancelChildrenLocked(id);
  if (a->job.state() == v1::RUNNING) {
    ScopedJobLog scope(&a->log);
    spdlog::info("cancel requested");
  }
  if (a->job.state() == v1::PENDING) {
    UnqueueLocked(id);
    a->job.set_state(v1::CANCELLED);
    a->job.set_end_time_ms(NowMs());
    if (absl::Status s = Persist(a->job); !s.ok()) return s;
    active_.erase(it);
    Touch(a.get());
    executor_->Release(id, /*cancel=*/true);  // e.g. a Slurm task left from before a restart
    ScopedJobLog scope(&a->log);
    spdlog::info("cancelled while pending");
  }
  return a->job;
}

absl::Status JobManager::Delete(const std::string& id) {
  {
    std::unique_lock lock(mu_);
    // A job that has ended but whose record is still being written is waited for.
    auto ended_but_recording = [&] {
      auto it = active_.find(id);
      return it != active_.end() && it->second->job.state() != v1::PENDING &&
             it->second->job.state() != v1::RUNNING;
    };
    change_cv_.wait_for(lock, std::chrono::seconds(30), [&] { return !ended_but_recording(); });
    if (active_.contains(id)) {
      return absl::FailedPreconditionError(absl::StrCat("job '", id, "' has not ended; cancel it first"));
    }
    if (auto u = unrecorded_.find(id); u != unrecorded_.end()) {
      return absl::UnavailableError(absl::StrCat("job '", id, "': its outcome is not stored yet (",
                                                 u->second->why.message(), "); delete it once it is"));
    }
  }
  if (absl::Status s = DeleteStudyChildren(id); !s.ok()) return s;
  absl::StatusOr<bool> deleted = store_->Delete(id);
  NoteWrite(deleted.status());
  if (!deleted.ok()) return deleted.status();
  if (!*deleted) return absl::NotFoundError(absl::StrCat("job '", id, "' not found"));
  return absl::OkStatus();
}

absl::StatusOr<v1::JobResult> JobManager::Result(const std::string& id) {
  absl::StatusOr<v1::Job> job = Get(id);
  if (!job.ok()) return job.status();
  if (job->state() != v1::SUCCEEDED) {
    return absl::FailedPreconditionError(
        absl::StrCat("job '", id, "' is ", v1::JobState_Name(job->state()), "; results exist only for SUCCEEDED jobs"));
  }
  {
    std::lock_guard lock(mu_);
    if (auto u = unrecorded_.find(id); u != unrecorded_.end() && u->second->succeeded) {
      v1::JobResult result;
      if (!result.ParseFromString(u->second->result)) return absl::DataLossError("the held result is unreadable");
      return result;
    }
  }
  absl::StatusOr<std::optional<std::string>> bytes = store_->Result(id);
  if (!bytes.ok()) return bytes.status();
  v1::JobResult result;
  if (!*bytes || !result.ParseFromString(**bytes)) return absl::DataLossError("the stored result is unreadable");
  return result;
}

absl::StatusOr<v1::Export> JobManager::GetExport(const std::string& id, const std::string& name) {
  if (absl::StatusOr<v1::JobResult> r = Result(id); !r.ok()) return r.status();
  std::optional<std::string> held;
  {
    std::lock_guard lock(mu_);
    if (auto u = unrecorded_.find(id); u != unrecorded_.end()) {
      for (const auto& [n, d] : u->second->exports)
        if (n == name) held = d;
      if (!held) return absl::NotFoundError(absl::StrCat("job '", id, "' has no export '", name, "'"));
    }
  }
  absl::StatusOr<std::optional<std::string>> data =
      held ? absl::StatusOr<std::optional<std::string>>(held) : store_->ExportData(id, name);
  if (!data.ok()) return data.status();
  if (!*data) return absl::NotFoundError(absl::StrCat("job '", id, "' has no export '", name, "'"));
  v1::Export e;
  e.set_name(name);
  // content_type: set by the API handlers (server/api/export_headers.h).
  e.set_data(**data);
  return e;
}

absl::StatusOr<std::pair<v1::Job, uint64_t>> JobManager::WaitForChange(const std::string& id, uint64_t seen_version,
                                                                        int timeout_ms) {
  std::unique_lock lock(mu_);
  auto it = active_.find(id);
  if (it != active_.end()) {
    std::shared_ptr<Active> a = it->second;
    change_cv_.wait_for(lock, std::chrono::milliseconds(timeout_ms),
                        [&] { return a->version != seen_version || stopping_ || !active_.contains(id); });
    return std::make_pair(a->job, a->version);
  }
  lock.unlock();
  absl::StatusOr<v1::Job> job = Get(id);
  if (!job.ok()) return job.status();
  return std::make_pair(*job, ~uint64_t{0});
}

}  // namespace gaga
