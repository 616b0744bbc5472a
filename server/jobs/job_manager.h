// Jobs: admission, a bounded priority queue, a worker pool, cancellation,
// progress, and durability through storage/JobStore. Transport-agnostic: the
// gRPC and REST handlers call it.
//
//   - Submit validates the spec (INVALID_ARGUMENT with field violations),
//     honours request_id idempotency, refuses when the queue is full
//     (RESOURCE_EXHAUSTED), and writes the PENDING record to SQLite before it
//     returns.
//   - Workers run jobs off the gRPC/HTTP threads through an Executor
//     (server/jobs/executor.h): in-process through the stage cache by default,
//     where two jobs that need the same stage output at once compute it once
//     (server/run/single_flight.h; the waiter's progress.detail says so), or as
//     Slurm tasks (server/slurm/slurm_executor.h).
//   - Cores: options.workers jobs compute at once, each holding one core of
//     the manager's CpuBudget (core/parallel.h) while it runs. A job that
//     waits for another job's stage output lends its core
//     (ExecutionRequest::core): a queued job starts on it (on one of
//     kThreadsPerCore - 1 standby workers per core, for an executor that runs
//     jobs in process), or, with nothing queued, the stage being waited for runs
//     on it too (its parallel loops borrow idle cores and give them back
//     between chunks when a job wants one). A job whose wait ends takes a
//     core back before any queued job starts. Results do not depend on it.
//   - Cancel sets the job's flag; every stage polls it (explore per block,
//     organize per chunk, the GA every iteration), so it lands within ~200 ms.
//   - On start, jobs left PENDING or RUNNING by a crash are queued again,
//     except a job the server stopped twice while running it: before each
//     in-process run (Executor::runs_in_process) its attempt count is stored
//     (storage/job_store.h), a shutdown hands the attempt back, and a job
//     found RUNNING with kMaxInterruptedRuns attempts is marked FAILED
//     ("the server stopped twice while running this job; not run again ..."),
//     so a job that kills the server cannot do so at every start. Study
//     parents (their children are counted) and remote jobs are not counted.
//   - No exception leaves a worker: a job whose stages (or resolution, or a
//     study's table) throw fails with RESOURCE_EXHAUSTED for an allocation
//     failure, INTERNAL otherwise (server/run/exception_status.h); a study that
//     fails so cancels its children.
//   - Faults of the disk (full, read-only, I/O errors; storage/job_store.h):
//     while the database takes no writes, Submit is refused with the store's
//     status (RESOURCE_EXHAUSTED "the disk holding FILE is full ..." or
//     UNAVAILABLE "the database FILE is read-only ...") and no queued job is
//     started (its start could not be recorded). A job's outcome is written
//     with kOutcomeRetries retries and then, if it still fails, kept in
//     memory: readers see the job ended (its result and exports too, with a
//     progress.detail saying it is not stored yet), Health() counts it, and a
//     background writer retries it (and, with none pending, probes the
//     database) with backoff from 0.5 s to kMaxRetrySeconds until a write
//     succeeds; then work resumes. Nothing is lost while the process lives;
//     an outcome still unstored at shutdown leaves the job RUNNING in the
//     file, so the next start runs it again.
//   - Drain stops admission and the start of queued jobs and gives running
//     jobs a grace period to finish; Shutdown then interrupts what still runs
//     and leaves it PENDING in the store, so the next start runs it.
//   - Log lines about a job carry "[job=ID stage=STAGE]" (server/jobs/job_log.h).
//   - A study spec (server/spec/study.h) runs as a parent job on a thread of
//     its own, not on a worker: it creates its child jobs (ordinary records
//     with parent_id, queued with the parent's priority, not counted against
//     max_queue; the study itself counts against it until it ends), follows
//     their progress (woken by their changes) while the workers run them in
//     the queue's order with every other queued job, and
//     stores the table as its result. Parents start as soon as they are
//     admitted (in priority order), so every submitted study has its children
//     queued and no worker waits on a parent. A drain lets its running
//     children finish and then leaves the study PENDING. Cancelling the
//     parent cancels its children; after a restart the parent finds the
//     children it already has and reruns none that ended; deleting it
//     deletes them.
//   - With a batch executor (Executor::batch(), e.g. Slurm) the children are
//     not queued on the workers: the parent submits all unfinished ones as
//     one batch (one sbatch --array; after a restart the recorded tasks are
//     reattached, and children with a stored outcome are never submitted
//     again) and mirrors each task into its child's record: PENDING with the
//     scheduler's detail while queued, RUNNING with stage, fraction and detail
//     while it runs, and at its end the same record a worker writes
//     (SUCCEEDED with the collected result and exports, FAILED with the
//     task's error, CANCELLED). Cancelling the parent cancels the batch;
//     shutting down leaves it running for the next start; a drain lets
//     results arrive until the shutdown.
//
// Thread safety: every public method is thread-safe.
#ifndef GAGA_SERVER_JOB_MANAGER_H_
#define GAGA_SERVER_JOB_MANAGER_H_

#include <atomic>
#include <condition_variable>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <thread>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "core/parallel.h"
#include "gaga/v1/service.pb.h"
#include "server/jobs/executor.h"
#include "server/jobs/job_log.h"
#include "server/run/job_runner.h"
#include "server/spec/model_registry.h"
#include "storage/job_store.h"
#include "storage/stage_cache.h"

namespace gaga {

struct StudyPlan;  // server/spec/study.h

// Whether the manager can take work now (Health()).
struct JobManagerHealth {
  bool accepting_work = true;  // Submit would be admitted (queue room aside)
  // Why not: the store's write fault, or the drain; OK while accepting.
  absl::Status reason;
  int unrecorded_outcomes = 0;  // ended jobs whose outcome is held in memory
};

struct JobManagerOptions {
  // Jobs computing at once (the cores of the CpuBudget; see above); 0 =
  // hardware concurrency.
  int workers = 0;
  int threads_per_job = 1;   // worker threads inside one job's stages
  int max_queue = 256;       // pending jobs admitted before RESOURCE_EXHAUSTED
  // Resolves JobSpec.model at submit and at run time (not owned; must outlive
  // the manager). nullptr: the built-in models only.
  const ModelRegistry* models = nullptr;
  // Runs the jobs (not owned; must outlive the manager). nullptr: a
  // LocalExecutor over the stage cache, owned by the manager.
  Executor* executor = nullptr;
  // The owned LocalExecutor's in-memory space budget (0: DefaultSpaceMemoryBytes()).
  size_t memory_cache_bytes = 0;
  // Per job: a spec whose estimate exceeds them is refused at submit
  // (RESOURCE_EXHAUSTED naming the field), and fails so at run time.
  JobLimits job_limits;
  // Outcome writes after the first failed one, before the outcome is held in
  // memory for the background writer, and their delays (doubling).
  int outcome_retries = 3;
  double outcome_retry_seconds = 0.1;
  // The background writer's longest wait between tries (seconds).
  double max_retry_seconds = 5.0;
};

// Runs a job may start without ending before the server stops it for good.
inline constexpr int kMaxInterruptedRuns = 2;
// Worker threads per core for an executor that runs jobs in process: one
// computes, the others stand by to start queued jobs on cores that waiting
// jobs lend (see "Cores" above).
inline constexpr int kThreadsPerCore = 4;

class JobManager {
 public:
  // Opens the job records and recovers unfinished jobs. `store` and `cache`
  // are not owned and must outlive the manager. Call Start() to run workers.
  static absl::StatusOr<std::unique_ptr<JobManager>> Create(JobStore* store, StageCache* cache,
                                                            const JobManagerOptions& options);
  ~JobManager();  // calls Shutdown()

  void Start();
  // Stops admitting jobs (Submit is UNAVAILABLE) and starting queued ones,
  // then waits up to `grace_seconds` for the running jobs to end. Returns how
  // many still run. Idempotent; Shutdown() follows it.
  int Drain(double grace_seconds);
  // Stops admitting jobs, interrupts running ones (left PENDING for the next
  // start) and joins the workers. Idempotent.
  void Shutdown();

  absl::StatusOr<v1::Job> Submit(const v1::SubmitJobRequest& request);
  absl::StatusOr<v1::Job> Get(const std::string& id);
  absl::StatusOr<v1::ListJobsResponse> List(const v1::ListJobsRequest& request);
  absl::StatusOr<v1::Job> Cancel(const std::string& id);
  absl::Status Delete(const std::string& id);
  absl::StatusOr<v1::JobResult> Result(const std::string& id);
  absl::StatusOr<v1::Export> GetExport(const std::string& id, const std::string& name);
  // Blocks until the job differs from `seen_version` (or ends, or timeout),
  // then returns it with its version. NOT_FOUND for an unknown job.
  absl::StatusOr<std::pair<v1::Job, uint64_t>> WaitForChange(const std::string& id, uint64_t seen_version,
                                                             int timeout_ms);
  // The stage cache jobs run through (not owned; may be null).
  StageCache* cache() const { return cache_; }
  // The model registry jobs resolve through (not owned; nullptr: the built-ins).
  const ModelRegistry* models() const { return options_.models; }
  // Whether Submit would admit work now and why not (see above).
  JobManagerHealth Health();

 private:
  struct Active {
    Active(const v1::Job& j, int64_t s) : job(j), seq(s), log(j.id()) {}
    v1::Job job;
    int64_t seq;  // the store's insertion order (the queue key with the priority)
    std::atomic<bool> cancel{false};
    bool counted = false;  // this run's start added an attempt
    uint64_t version = 1;
    double started = 0;        // steady seconds
    double stage_started = 0;  // steady seconds, when progress.stage began
    JobLogContext log;
  };
  // An ended job's outcome as it is to be stored (now, or by the background
  // writer), and what to do once it is.
  struct Outcome {
    v1::Job job;
    bool succeeded = false;  // Finish with the result and exports
    std::string result;      // serialized JobResult
    std::vector<std::pair<std::string, std::string>> exports;
    JobStore::Attempt attempt = JobStore::Attempt::kKeep;
    std::function<void()> on_stored;  // e.g. the executor's Release; may be empty
    absl::Status why;                 // the last failed write (for readers)
  };
  JobManager(JobStore* store, StageCache* cache, JobManagerOptions options)
      : store_(store), cache_(cache), options_(options) {
    if (!options_.executor) own_executor_ = std::make_unique<LocalExecutor>(cache, options_.memory_cache_bytes);
    executor_ = options_.executor ? options_.executor : own_executor_.get();
  }
  void WorkerLoop();
  // Takes a core and the first queued job (false: stopping). Sets *id.
  bool NextJob(std::string* id);
  // Starts admitted study parents, each on a thread of its own, and joins
  // those that ended.
  void ParentLoop();
  // Queues `id` for a worker, or a study parent for ParentLoop (requires mu_).
  void QueueLocked(const std::string& id, int priority, int64_t seq, bool study);
  // What max_queue bounds: queued jobs that a client submitted and studies
  // not yet ended (pending or running). A study's children are not counted;
  // each study has at most kMaxStudyChildren, so open studies bound them.
  int PendingSubmittedLocked() const;
  // Drops a queued job from its queue (requires mu_); false when not queued.
  bool UnqueueLocked(const std::string& id);
  // RunOne, and an exception that escapes it fails the job (logged). `core`:
  // the core the job holds (null for a study parent).
  void RunOneGuarded(const std::string& id, JobCore* core);
  void RunOne(const std::string& id, JobCore* core);
  // RunOne's start: the RUNNING record (an attempt counted for an in-process
  // run); false when it could not be stored and the job went back to the queue.
  bool StartLocked(const std::string& id, const std::shared_ptr<Active>& a);
  // Writes a job's end (or, when interrupted by shutdown, its return to
  // PENDING) as RunOne does after the executor: the record, the result and
  // exports of a SUCCEEDED one in one transaction, and drops it from active_.
  // A write that fails (after retries) leaves the outcome in unrecorded_ for
  // the background writer. `on_stored` runs once the end is stored (not for
  // a requeue), e.g. to let the executor release the job.
  void RecordOutcome(const std::string& id, const std::shared_ptr<Active>& a, absl::StatusOr<JobOutput> out,
                     bool study, std::function<void()> on_stored);
  absl::Status WriteOutcome(const std::string& id, const Outcome& o);
  // `o.job` as readers see it while it is not stored.
  static v1::Job Unstored(const Outcome& o);
  // The background writer: retries unrecorded_ (or probes the store) while
  // the store has a write fault or outcomes wait; one pass on exit.
  void WriterLoop();
  // One pass: true when a write succeeded.
  bool RetryWrites();
  // After a write of the store: updates writable_ from store_->write_fault(),
  // wakes the workers when writes work again and the writer when they do not
  // or outcomes wait. NoteWriteLocked requires mu_.
  void NoteWrite(const absl::Status& s);
  void NoteWriteLocked(const absl::Status& s);
  // Why writes are refused (requires mu_, !writable_).
  absl::Status WriteFaultLocked() const;
  // Progress of `stage` (static storage, e.g. from StageName) at fraction `f`
  // of it, placed in the job's overall fraction; logs a new stage, and
  // appends the stage it ends to job.stages (its wall-clock seconds), so a
  // running job lists the stages it finished. Requires mu_.
  void SetStageLocked(Active* a, const char* stage, double f);
  // The stage name with static storage equal to `stage`, or nullptr.
  static const char* StageName(std::string_view stage);
  // Writes the job's record (requires mu_; notes the outcome of the write).
  absl::Status Persist(const v1::Job& job);
  void Touch(Active* a);  // requires mu_
  // Appends the running stage (progress.stage) to job.stages with its
  // seconds so far: a job that ends unsuccessfully lists how far it got.
  static void EndStageLocked(Active* a, v1::Job* job);
  // Studies (server/jobs/study_runner.cc).
  absl::StatusOr<JobOutput> RunStudy(const std::string& id, const std::shared_ptr<Active>& a);
  // Creates the study's child records not made before (a restart keeps
  // those it finds) and queues them for the workers (not with a batch
  // executor). Fills `ids`.
  absl::Status CreateStudyChildren(const std::string& id, const std::shared_ptr<Active>& a, const StudyPlan& plan,
                                   bool batch, std::vector<std::string>* ids);
  // The study's table from its children's stored records and results.
  absl::StatusOr<JobOutput> StudyTable(const std::string& id, const StudyPlan& plan,
                                       const std::vector<std::string>& ids, const std::string& model);
  // Until every child in `ids` has ended: on the worker pool (the parent
  // follows them), or as one batch of `batch`.
  // CANCELLED when the parent is cancelled or the server stops, UNAVAILABLE
  // when a drain interrupts it.
  absl::Status RunChildrenOnWorkers(const std::string& id, const std::shared_ptr<Active>& a,
                                    const std::vector<std::string>& ids);
  absl::Status RunChildrenAsBatch(const std::string& id, const std::shared_ptr<Active>& a, BatchExecutor& batch,
                                  const std::vector<std::string>& ids);
  // The batch path's steps (server/jobs/study_batch.cc): a batch's children
  // as the parent follows them.
  struct Batch;
  // Resolves the open children's specs and submits them as one batch; ends
  // those that do not resolve or that the executor recorded no task for.
  // CANCELLED when the executor detached meanwhile.
  absl::Status SubmitBatch(const std::string& id, const std::shared_ptr<Active>& a, Batch& b);
  // Cancels the batch's tasks of cancelled children (all with the parent);
  // true when the parent was cancelled.
  bool CancelBatchTasks(const std::string& id, const std::shared_ptr<Active>& a, Batch& b);
  // Mirrors the batch's tasks into the children's records (ends the ended).
  void MirrorBatchTasks(const std::string& id, Batch& b);
  // A batch child RUNNING from the first sign of it running (requires mu_).
  void StartBatchChildLocked(const std::shared_ptr<Active>& c, const std::string& detail);
  // A batch child's end, recorded as RunOne records a job's (then its task is dropped).
  void EndBatchChild(Batch& b, const std::string& cid, absl::StatusOr<JobOutput> out, const std::string& detail);
  // Updates the parent's progress over its children (done = left active_)
  // when the counts changed or the fraction moved since `last`; returns the
  // counts. Requires mu_.
  struct StudyCounts {
    int done = -1, running = -1;
    double fraction = -1;
  };
  StudyCounts StudyProgressLocked(Active* a, const std::vector<std::string>& ids, StudyCounts* last);
  void CancelChildrenLocked(const std::string& parent_id);  // requires mu_
  // A study that failed by an exception: its children are cancelled (on the
  // workers), or its batch is cancelled and its open children end with `why`.
  void AbandonStudyChildren(const std::string& id, const absl::Status& why);
  absl::Status DeleteStudyChildren(const std::string& id);

  JobStore* store_;
  StageCache* cache_;
  JobManagerOptions options_;
  std::unique_ptr<Executor> own_executor_;
  Executor* executor_;
  std::mutex mu_;
  std::condition_variable work_cv_, change_cv_;
  bool stopping_ = false;
  std::atomic<bool> stopped_{false};  // stopping_, readable without mu_ (the budget's waits)
  bool draining_ = false;  // no admission, no new starts
  int running_ = 0;
  // Pending queues ordered by (-priority, seq): jobs for the workers, and
  // study parents for ParentLoop.
  std::map<std::pair<int, int64_t>, std::string> queue_, study_queue_;
  std::map<std::string, std::shared_ptr<Active>> active_;  // pending and running jobs
  std::unique_ptr<internal::CpuBudget> cpu_;  // options_.workers cores (made by Create)
  std::vector<std::thread> workers_;
  // Study parents' threads, and those of them that ended (ParentLoop joins them).
  std::thread parent_loop_;
  std::map<std::thread::id, std::thread> parents_;
  std::vector<std::thread::id> ended_parents_;
  // Disk faults: whether the store takes writes (from its last write), and
  // the ended jobs whose outcome it has not taken yet.
  bool writable_ = true;
  std::map<std::string, std::shared_ptr<Outcome>> unrecorded_;
  std::condition_variable writer_cv_;
  bool writer_kick_ = false, writer_stop_ = false;
  std::thread writer_;
};

}  // namespace gaga

#endif  // GAGA_SERVER_JOB_MANAGER_H_
