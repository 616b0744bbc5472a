// The Slurm executor (`gaga-server serve --executor slurm`): every job, or
// every child of a study, becomes a task in a spool directory on the
// cluster's shared filesystem (server/spool/spool.h) that a Slurm job runs with
// `gaga-server task` on a compute node. Slurm places and runs the work; the
// server keeps the API, the job records and the stage cache.
//
// A task's life:
//   1. The server writes the task into the spool (WriteSpoolTask: spec.json,
//      an uploaded model as models/<sha256>.textproto, the cached stage outputs
//      the task needs into blobs/), records the task (SlurmTaskStore,
//      before sbatch) and submits it: one `sbatch` for one job; one
//      `sbatch --array=<indices>%<array-limit>` over a task list
//      (arrays/<batch>.tasks) for many.
//   2. One poller thread runs one `squeue -j <ids>` per poll interval for all
//      tasks, and reads outcome.json (the source of truth: accounting may be
//      off, so sacct is not used) and progress.json of the tasks Slurm shows
//      running or no longer shows.
//   3. A task with an outcome has ended: SUCCEEDED (Collect reads result.pb and
//      the exports and ingests the stage outputs it computed into the cache,
//      IngestTaskBlobs) or FAILED with the job's own error. A task whose Slurm
//      job ended (or vanished) without an outcome (killed, node lost,
//      preempted, timed out) is submitted again, up to `retries` times, then
//      fails with Slurm's state, reason and exit code and the last lines of
//      its Slurm log.
//   4. Cancelling runs `scancel`. Detach (server shutdown) leaves the Slurm
//      jobs running; the next server start reloads the records, drops those
//      whose jobs have ended, and reattaches: a task is looked up by its Slurm
//      id (or, if the server died between recording it and sbatch returning,
//      by its Slurm job name) and never submitted twice while it runs.
//
// Shared stage outputs are computed once: when several tasks of one
// submission need a space that is neither in the cache nor in the spool, the
// first of them (the leader) is submitted alone and the rest go in as a second
// array with `--dependency=afterany:<leader>`; a later submission that needs a
// space an earlier, still running task computes depends on that task.
//
// Settings are checked at Create: the Slurm commands must be in PATH, the spool
// writable, and `sbatch --test-only` must accept the partition, account, time
// limit and CPUs per task; errors name the setting (slurm-partition, ...).
//
// Thread safety: all methods are thread-safe.
#ifndef GAGA_SERVER_SLURM_EXECUTOR_H_
#define GAGA_SERVER_SLURM_EXECUTOR_H_

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "server/jobs/executor.h"
#include "server/slurm/slurm_commands.h"
#include "server/slurm/slurm_settings.h"
#include "server/spool/spool.h"
#include "storage/job_store.h"
#include "storage/model_store.h"
#include "storage/slurm_task_store.h"
#include "storage/stage_store.h"

namespace gaga {

// Task states (TaskState, server/jobs/executor.h) as Slurm shows them:
// kSubmitting: recorded, sbatch not (yet) returned; kQueued: PENDING (its
// reason in TaskStatus::reason); kRunning: RUNNING, CONFIGURING, COMPLETING,
// or ended and its outcome not yet seen; kSucceeded: outcome SUCCEEDED;
// kFailed: outcome FAILED (the job's error), sbatch refused it, or out of
// retries; kCancelled: Cancel / Release(cancel) ran scancel.
// TaskStatus::scheduler_id is the Slurm job id ("123", or "123_4" for an
// array element).

class SlurmExecutor : public Executor, public BatchExecutor {
 public:
  // Checks `settings` (see above), opens the task records in the SQLite file
  // `db_path`, drops those whose owner job in `jobs` has ended, reattaches
  // to the rest and starts the poller. `cache` receives the stage outputs
  // tasks compute and supplies the ones they need; `jobs` (may be null: keep
  // every record) and `models` (may be null: built-in models only) are read.
  // None is owned; all must outlive the executor. FAILED_PRECONDITION naming
  // the setting for bad settings; UNAVAILABLE when Slurm does not answer.
  static absl::StatusOr<std::unique_ptr<SlurmExecutor>> Create(const SlurmSettings& settings,
                                                               const std::string& db_path, StageStore* cache,
                                                               JobStore* jobs, ModelStore* models);
  ~SlurmExecutor() override;  // detaches (Slurm jobs keep running) and stops the poller

  const SlurmSettings& settings() const { return settings_; }
  const Spool& spool() const { return *spool_; }

  // Executor: one job = one task (task id = job id), submitted, watched and
  // collected as below; a job whose task is already recorded (a restart)
  // is reattached, not submitted again. Progress comes from progress.json,
  // Progress.detail says where it is in Slurm ("Slurm job 123 running on n1").
  const char* name() const override { return "slurm"; }
  absl::StatusOr<JobOutput> Run(const ExecutionRequest& request) override;
  void Release(const std::string& owner, bool cancel) override;
  void Detach() override;

  // --- The array API (BatchExecutor, server/jobs/executor.h): a study parent and its children. ---
  //
  // Submits `tasks` for `owner` (the parent job's id): one sbatch --array
  // over one task list (plus a leader array first when they share a space
  // nobody has computed yet, see above); a single task is a plain sbatch.
  // Task ids are spool task ids: 1-128 of [A-Za-z0-9._-].
  // Tasks already recorded (after a restart) are reattached, not submitted
  // again; so a restarted parent simply calls SubmitTasks again with the
  // children it has not finished. The error of a refused sbatch names the
  // setting; its tasks are FAILED with it (others may have gone in).
  BatchExecutor* batch() override { return this; }
  absl::Status SubmitTasks(const std::string& owner, const std::vector<TaskRequest>& tasks) override;
  // Every recorded task of `owner`, in submission order; `detail` as Run's
  // Progress.detail ("Slurm job 123_4 pending (Priority)").
  std::vector<TaskStatus> Tasks(const std::string& owner) override;
  absl::StatusOr<TaskStatus> Task(const std::string& task_id);
  // Blocks until `owner`'s tasks changed since version `seen` (0: the first
  // call returns at once), the executor detaches, or `timeout_ms` passes;
  // returns the current version.
  uint64_t WaitForChange(const std::string& owner, uint64_t seen, int timeout_ms) override;
  // A SUCCEEDED task's result and exports, read from the spool; the stage
  // outputs it computed are ingested into the cache on the first call.
  // FAILED_PRECONDITION unless SUCCEEDED.
  absl::StatusOr<JobOutput> Collect(const std::string& task_id) override;
  // scancel for `owner`'s tasks (all, or those in `task_ids`) still queued or
  // running; they end CANCELLED. The Slurm jobs' own end is not waited for.
  absl::Status Cancel(const std::string& owner, const std::vector<std::string>& task_ids) override;
  absl::Status Cancel(const std::string& owner) { return Cancel(owner, {}); }
  // Drops one task's record and its spool directory (a study child whose
  // result the parent has stored). Release(owner, ...) drops all of owner's.
  void ReleaseTask(const std::string& task_id) override;

  // True once Detach ran (the server is stopping): a study parent then
  // returns without cancelling its children, which the next start reattaches.
  bool detached() override;

  // Counters for tests and benchmarks.
  int sbatch_count();      // successful sbatch submissions
  int collected_count();   // tasks whose outputs were ingested by Collect

 private:
  // The parts of the executor, one file each: the record of a task
  // (slurm_task.h); the executor glue (slurm_executor.cc); submission
  // (slurm_submit.cc); the poller (slurm_poll.cc); Run and Collect
  // (slurm_run.cc).
  struct TaskRec;
  struct SubmitPlan;
  struct PollSnap;
  struct PollSeen;
  SlurmExecutor(SlurmSettings settings, Spool spool, std::unique_ptr<SlurmTaskStore> store, StageStore* cache,
                JobStore* jobs, ModelStore* models);
  absl::Status Load();
  // A task recorded before sbatch returned: its Slurm job found by name, or marked to submit.
  void FindByName(TaskRec& t);

  // Submission (slurm_submit.cc). All need submit_mu_.
  // The requests not recorded yet (recorded ones are reattached); errors for bad requests.
  absl::Status SelectFresh(const std::vector<TaskRequest>& requests, std::vector<const TaskRequest*>* fresh);
  // Writes each task into the spool; `missing[i]`: the stage keys task i needs that the spool lacks.
  absl::Status WriteTasks(const std::vector<const TaskRequest*>& fresh,
                          std::vector<std::vector<std::string>>* missing);
  // Records the tasks and decides who computes what (leaders, followers, dependents).
  absl::StatusOr<SubmitPlan> RecordTasks(const std::string& owner, const std::string& batch,
                                         const std::vector<const TaskRequest*>& fresh,
                                         const std::vector<std::vector<std::string>>& missing);
  absl::Status SubmitPlanned(const SubmitPlan& plan, const std::string& batch);
  // One sbatch for `group` (tasks of one batch); sets their Slurm ids.
  absl::Status SubmitGroup(const std::vector<std::shared_ptr<TaskRec>>& group, const std::string& batch,
                           const std::vector<std::string>& depends_on, bool retry);
  // Records sbatch's answer `master` for `group`; the Slurm ids cancelled while sbatch ran.
  std::vector<std::string> ApplySubmission(const std::vector<std::shared_ptr<TaskRec>>& group,
                                           const std::string& batch, const absl::StatusOr<std::string>& master);

  // The poller (slurm_poll.cc).
  void PollLoop();
  void PollOnce();
  void ServiceRequests();  // pending releases and failed scancels
  void ResubmitOrphans(const std::vector<std::shared_ptr<TaskRec>>& orphans);
  // Outcomes and progress of `snaps`, read without the lock.
  std::vector<PollSeen> ReadTaskFiles(const std::vector<PollSnap>& snaps, bool listed,
                                      const std::map<std::string, SqueueEntry>& entries);
  // Applies what the poll saw; returns the tasks lost past the grace period. Takes mu_.
  std::vector<std::shared_ptr<TaskRec>> ApplyPoll(const std::vector<PollSnap>& snaps,
                                                  const std::vector<PollSeen>& seen, bool listed);
  bool ApplySqueue(TaskRec& t, const PollSeen& s, double now, bool* lost);  // needs mu_; true if changed
  void ApplyOutcome(TaskRec& t, const TaskOutcome& outcome);                // needs mu_
  void Reap(std::vector<std::shared_ptr<TaskRec>> lost);
  std::string LossDetail(const TaskRec& t);  // why a lost task ended (scontrol, its log)

  absl::Status Persist(const TaskRec& t);          // needs mu_
  void Bump(const std::string& owner);             // needs mu_
  void ForgetProducer(const std::string& task_id);  // needs mu_: the stage keys it no longer computes
  std::string Describe(const TaskRec& t);          // the Progress.detail line; needs mu_
  void DoRelease(const std::string& owner, const std::string& task_id, bool cancel);

  const SlurmSettings settings_;
  std::optional<Spool> spool_;
  std::unique_ptr<SlurmTaskStore> store_;
  StageStore* cache_;
  JobStore* jobs_;
  ModelStore* models_;

  std::mutex submit_mu_;  // one submission (sbatch) at a time; taken before mu_
  std::mutex mu_;
  std::condition_variable changed_;  // task changes, detach
  std::condition_variable poll_cv_;  // wakes the poller
  bool poll_now_ = false;
  bool detached_ = false;
  bool stopping_ = false;
  std::map<std::string, std::shared_ptr<TaskRec>> tasks_;  // by task id
  std::vector<std::string> order_;                          // task ids in submission order
  std::map<std::string, uint64_t> versions_;                // by owner
  std::map<std::string, std::string> producers_;            // stage key -> task id computing it
  struct PendingRelease {
    std::string owner, task_id;
    bool cancel;
  };
  std::deque<PendingRelease> releases_;
  std::vector<std::string> rescancel_;  // Slurm ids whose scancel failed; retried by the poller
  int sbatch_count_ = 0, collected_count_ = 0;
  uint64_t batch_counter_ = 0;
  std::thread poller_;
};

}  // namespace gaga

#endif  // GAGA_SERVER_SLURM_EXECUTOR_H_
