// Where a job's stages run. The job manager (server/job_manager.h) owns the
// job records, the queue, cancellation and progress; an Executor only runs
// one admitted job to its end and hands back its result:
//
//   - LocalExecutor (here): in-process, on the manager's worker thread,
//     through the SQLite stage cache with single-flight leases (the default,
//     `serve --executor local`).
//   - SlurmExecutor (server/slurm_executor.h): as a task of a Slurm cluster
//     through a spool directory (`serve --executor slurm`).
//
// Both run the same job runner (server/job_runner.h), so the same spec and
// seed give the same result, bit for bit, on either.
//
// Thread safety: implementations are thread-safe; Run is called concurrently
// from the manager's workers, one call per job at a time.
#ifndef GAGA_SERVER_EXECUTOR_H_
#define GAGA_SERVER_EXECUTOR_H_

#include <atomic>
#include <functional>
#include <string>

#include "absl/status/statusor.h"
#include "gaga/v1/job.pb.h"
#include "server/job_runner.h"
#include "server/job_spec.h"
#include "server/single_flight.h"

namespace gaga {

class StageStore;

// One job to run. Pointers are not owned and outlive the Run call.
struct ExecutionRequest {
  std::string job_id;
  v1::JobSpec spec;                        // as submitted
  const ResolvedJob* job = nullptr;        // `spec` resolved (model loaded, defaults filled in)
  int threads = 1;                         // threads inside the job (the local executor's setting)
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
  // for the next server start to reattach to.
  virtual absl::StatusOr<JobOutput> Run(const ExecutionRequest& request) = 0;

  // The manager has recorded the end of `job_id` (after Run returned, or a
  // cancel before it ran): drop what the executor keeps for it. With
  // `cancel`, also stop work still running for it elsewhere (a job cancelled
  // while queued after a restart may still have a Slurm task).
  virtual void Release(const std::string& job_id, bool cancel) { (void)job_id, (void)cancel; }

  // The server is stopping: Run calls return CANCELLED within their polling
  // interval and leave remote work running. Idempotent.
  virtual void Detach() {}
};

// In-process execution through the SQLite stage cache (may be null: no
// cache); concurrent jobs that need the same stage output compute it once.
class LocalExecutor : public Executor {
 public:
  explicit LocalExecutor(StageStore* cache) : cache_(cache) {}
  const char* name() const override { return "local"; }
  absl::StatusOr<JobOutput> Run(const ExecutionRequest& request) override;

 private:
  StageStore* cache_;
  SingleFlight single_flight_;
};

}  // namespace gaga

#endif  // GAGA_SERVER_EXECUTOR_H_
