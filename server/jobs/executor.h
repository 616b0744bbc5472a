// Where a job's stages run. The job manager (server/jobs/job_manager.h) owns the
// job records, the queue, cancellation and progress; an Executor only runs
// one admitted job to its end and hands back its result:
//
//   - LocalExecutor (here): in-process, on the manager's worker thread,
//     through the SQLite stage cache with single-flight leases (the default,
//     `serve --executor local`).
//   - SlurmExecutor (server/slurm/slurm_executor.h): as a task of a Slurm cluster
//     through a spool directory (`serve --executor slurm`).
//
// Both run the same job runner (server/run/job_runner.h), so the same spec and
// seed give the same result, bit for bit, on either.
//
// Batches (optional): an executor that can take many jobs of one owner as one
// submission (the Slurm executor: one `sbatch --array` for a study's
// children) also implements BatchExecutor below and returns it from
// Executor::batch(). The study runner (server/jobs/study_runner.cc) then hands it
// all of a study's unfinished children at once and mirrors the tasks' states
// into the child job records, instead of queueing the children on the worker
// pool; with batch() == nullptr (the local executor) every child is one Run.
//
// Thread safety: implementations are thread-safe; Run is called concurrently
// from the manager's workers, one call per job at a time.
#ifndef GAGA_SERVER_EXECUTOR_H_
#define GAGA_SERVER_EXECUTOR_H_

#include <atomic>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/parallel.h"
#include "gaga/v1/job.pb.h"
#include "server/run/job_runner.h"
#include "server/spec/job_spec.h"
#include "server/run/single_flight.h"

namespace gaga {

class StageStore;
class BatchExecutor;

// The core a running job holds on its job manager's CpuBudget
// (core/parallel.h; server/jobs/job_manager.h). Made by the worker that took
// the core for the job; gives it back when destroyed. An executor lends it
// while the job waits for something another job computes (Lend), so a
// queued job or a running stage uses it, and takes a core back before it
// computes again (Reclaim). Not thread-safe: used by the job's own thread.
class JobCore {
 public:
  // `budget` may be null (nothing is counted); the caller holds one of its cores.
  explicit JobCore(internal::CpuBudget* budget) : budget_(budget), held_(budget != nullptr) {}
  ~JobCore() {
    if (held_) budget_->Release();
  }
  JobCore(const JobCore&) = delete;
  JobCore& operator=(const JobCore&) = delete;
  internal::CpuBudget* budget() const { return budget_; }
  bool held() const { return held_; }
  // Gives the core back while the job waits (no-op when not held).
  void Lend() {
    if (!held_) return;
    held_ = false;
    budget_->Release();
  }
  // Takes a core again, before every job that has not started; false (and no
  // core) when give_up() holds first (a cancel, say). No-op when held.
  bool Reclaim(const std::function<bool()>& give_up) {
    if (held_ || !budget_) return true;
    held_ = budget_->Acquire(internal::CpuBudget::Turn::kResume, give_up);
    return held_;
  }

 private:
  internal::CpuBudget* const budget_;
  bool held_;
};

// One job to run. Pointers are not owned and outlive the Run call.
struct ExecutionRequest {
  std::string job_id;
  v1::JobSpec spec;                        // as submitted
  const ResolvedJob* job = nullptr;        // `spec` resolved (model loaded, defaults filled in)
  int threads = 1;                         // threads inside the job (the local executor's setting)
  // The core the job holds (see JobCore; may be null): lent while the job
  // waits for another job, and the budget its stages' parallel loops borrow
  // idle cores from.
  JobCore* core = nullptr;
  const std::atomic<bool>* cancelled = nullptr;  // set by CancelJob (and by shutdown, after Detach)
  // The stage running and its fraction done, as RunOptions::on_stage.
  std::function<void(const char* stage, double fraction)> on_stage;
  // A line for Progress.detail (what the job waits for, where it runs); "" clears it.
  std::function<void(const std::string& detail)> on_detail;
};

class Executor {
 public:
  virtual ~Executor() = default;
  virtual const char* name() const = 0;

  // Runs the job to its end (blocking) and returns its result and exports,
  // or the job's error. CANCELLED when `cancelled` was set: the job's work
  // has been stopped (also remote work), or, after Detach, left running
  // for the next server start to reattach to. Should not throw; the manager
  // turns an exception that escapes into the job's failure anyway
  // (server/run/exception_status.h).
  virtual absl::StatusOr<JobOutput> Run(const ExecutionRequest& request) = 0;

  // The manager has recorded the end of `job_id` (after Run returned, or a
  // cancel before it ran): drop what the executor keeps for it. With
  // `cancel`, also stop work still running for it elsewhere (a job cancelled
  // while queued after a restart may still have a Slurm task).
  virtual void Release(const std::string& job_id, bool cancel) { (void)job_id, (void)cancel; }

  // The server is stopping: Run calls return CANCELLED within their polling
  // interval and leave remote work running. Idempotent.
  virtual void Detach() {}

  // The batch interface, when this executor takes many jobs as one
  // submission (see above); nullptr: one Run call per job. Not owned.
  virtual BatchExecutor* batch() { return nullptr; }

  // True when Run computes the job's stages in this process, so a job that
  // crashes the process is counted against it: the manager persists an
  // attempt before each Run and fails a job the server stopped twice while
  // running (server/jobs/job_manager.h). False (remote work) counts nothing.
  virtual bool runs_in_process() const { return false; }
};

// --- Batches: many tasks of one owner (a study parent's children). ---

enum class TaskState {
  kSubmitting = 1,  // recorded; not (yet) accepted by the scheduler
  kQueued = 2,      // waiting in the scheduler (its reason in TaskStatus::reason)
  kRunning = 3,     // running, or ended and its outcome not yet seen
  kSucceeded = 4,   // has a result: Collect it
  kFailed = 5,      // the job's own error, a refused submission, or out of retries (TaskStatus::error)
  kCancelled = 6,   // cancelled through Cancel
};
const char* TaskStateName(TaskState s);  // "SUBMITTING", "QUEUED", ...
inline bool TaskEnded(TaskState s) {
  return s == TaskState::kSucceeded || s == TaskState::kFailed || s == TaskState::kCancelled;
}

// A task to submit: its id (a job's or a study child's id), its spec as
// submitted, and that spec resolved (not owned; only used during the call).
struct TaskRequest {
  std::string task_id;
  v1::JobSpec spec;
  const ResolvedJob* job = nullptr;
};

// One task as the executor sees it.
struct TaskStatus {
  std::string task_id, owner;
  TaskState state = TaskState::kSubmitting;
  std::string scheduler_id;  // the scheduler's id of the current submission (Slurm: "123", or "123_4" in an array)
  int attempts = 0;          // submissions so far (1 + retries used)
  std::string reason;        // why it waits (the scheduler's pending reason), or why the last attempt was lost
  std::string node;          // where it runs
  std::string stage;         // while running: the job's stage (explore, organize, find_path, ...)
  double fraction = 0;       // that stage's fraction done
  std::string detail;        // a line for Progress.detail: where it is ("Slurm job 123_4 running on n1")
  absl::Status error;        // kFailed: the job's error, or the scheduler's failure naming the setting at fault
};

class BatchExecutor {
 public:
  virtual ~BatchExecutor() = default;
  // Submits `tasks` for `owner` as one submission. Tasks already recorded
  // (e.g. before a server restart) are reattached, not submitted again, so
  // a restarted owner simply submits the tasks it has not finished. On a
  // refused submission the error names the setting and its tasks are
  // kFailed with it (others may have gone in); UNAVAILABLE after Detach.
  virtual absl::Status SubmitTasks(const std::string& owner, const std::vector<TaskRequest>& tasks) = 0;
  // Every recorded task of `owner`, in submission order.
  virtual std::vector<TaskStatus> Tasks(const std::string& owner) = 0;
  // Blocks until `owner`'s tasks changed since version `seen` (0: returns at
  // once), the executor detaches, or `timeout_ms` passes; returns the
  // current version.
  virtual uint64_t WaitForChange(const std::string& owner, uint64_t seen, int timeout_ms) = 0;
  // A kSucceeded task's result and exports (the stage outputs it computed go
  // into the stage cache on the first call); FAILED_PRECONDITION otherwise.
  virtual absl::StatusOr<JobOutput> Collect(const std::string& task_id) = 0;
  // Stops `owner`'s tasks (all, or those in `task_ids`) still queued or
  // running; they end kCancelled.
  virtual absl::Status Cancel(const std::string& owner, const std::vector<std::string>& task_ids) = 0;
  // Drops one task's record (its owner has stored its outcome).
  virtual void ReleaseTask(const std::string& task_id) = 0;
  // True once Detach ran (the server is stopping): the owner then returns
  // without cancelling its tasks, which the next start reattaches.
  virtual bool detached() = 0;
};

// In-process execution through the SQLite stage cache (may be null: no
// cache); concurrent jobs that need the same stage output compute it once,
// and a job waiting for another's output lends its core (ExecutionRequest::core)
// until the wait ends; its stages' parallel loops borrow idle cores.
// The default in-memory space budget: a quarter of physical memory, at most 4
// GiB (the reptile's two explored spaces at 5 deg take 2.7 GB; the other
// quadrupeds' at most 0.4 GB), so that the whole results chapter, with its
// running jobs' own memory, stays under 8 GiB.
size_t DefaultSpaceMemoryBytes();

class LocalExecutor : public Executor {
 public:
  // `memory_bytes`: the budget of explored and constrained spaces kept decoded
  // in memory between jobs (0: DefaultSpaceMemoryBytes()).
  explicit LocalExecutor(StageStore* cache, size_t memory_bytes = 0)
      : cache_(cache), memory_(memory_bytes > 0 ? memory_bytes : DefaultSpaceMemoryBytes()) {}
  const char* name() const override { return "local"; }
  // An exception from the stages fails the job: RESOURCE_EXHAUSTED for an
  // allocation failure, INTERNAL otherwise (server/run/exception_status.h).
  absl::StatusOr<JobOutput> Run(const ExecutionRequest& request) override;
  bool runs_in_process() const override { return true; }

 private:
  StageStore* cache_;
  SingleFlight single_flight_;
  QuadListCache quad_lists_;  // fore lists shared by this server's quadrupedal jobs
  // Spaces shared by this server's jobs (see the constructor).
  MemoryCache memory_;
};

}  // namespace gaga

#endif  // GAGA_SERVER_EXECUTOR_H_
