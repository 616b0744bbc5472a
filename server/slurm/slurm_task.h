// The Slurm executor's record of one task (internal to server/slurm/): the
// stored row (storage/slurm_task_store.h) and what the poller last saw of it.
// Guarded by SlurmExecutor::mu_ (see server/slurm/slurm_executor.h).
#ifndef GAGA_SERVER_SLURM_SLURM_TASK_H_
#define GAGA_SERVER_SLURM_SLURM_TASK_H_

#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "server/jobs/executor.h"
#include "server/slurm/slurm_commands.h"
#include "server/slurm/slurm_executor.h"
#include "server/spool/spool.h"
#include "storage/slurm_task_store.h"

namespace gaga {

// Submitting, queued or running: the task has not ended.
inline bool Active(TaskState s) {
  return s == TaskState::kSubmitting || s == TaskState::kQueued || s == TaskState::kRunning;
}

struct SlurmExecutor::TaskRec {
  SlurmTaskRow row;
  TaskState state() const { return static_cast<TaskState>(row.state); }
  void set_state(TaskState s) { row.state = static_cast<int>(s); }
  std::string pending_reason, node, stage;
  double fraction = 0;
  absl::Status error;
  double lost_since = 0;   // steady seconds at which Slurm was first seen without the job running; 0: not
  std::string lost_what;   // what Slurm said then
  bool orphan = false;     // recorded before sbatch returned, and Slurm knows no such job: submit it
  bool ingested = false;   // Collect stored its stage outputs
};

// Who computes what in one submission (see slurm_executor.h): groups that
// become sbatch calls.
struct SlurmExecutor::SubmitPlan {
  std::vector<std::shared_ptr<TaskRec>> leaders;    // first to compute a missing space
  std::vector<std::shared_ptr<TaskRec>> free;       // need nothing missing
  std::vector<std::shared_ptr<TaskRec>> followers;  // wait for this submission's leaders
  std::map<std::vector<std::string>, std::vector<std::shared_ptr<TaskRec>>> dependents;  // by producer Slurm ids
};

// A task as one poll found it (under the lock) ...
struct SlurmExecutor::PollSnap {
  std::shared_ptr<TaskRec> t;
  std::string slurm_id;
};

// ... and what the poll saw of it (without the lock).
struct SlurmExecutor::PollSeen {
  const SqueueEntry* entry = nullptr;
  std::optional<TaskOutcome> outcome;
  bool has_progress = false;
  std::string stage;
  double fraction = 0;
};

}  // namespace gaga

#endif  // GAGA_SERVER_SLURM_SLURM_TASK_H_
