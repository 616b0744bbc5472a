// The sbatch command line of one submission (one task, or one array over a
// task list), where its Slurm log goes, and running it.
//
// A single task runs `<worker> task --spool <spool> --task <id>` and logs to
// tasks/<id>/slurm-<job id>.log; an array runs `<worker> task --spool <spool>
// --task-list arrays/<batch>.tasks` as --array=<indices>%<array-limit> and
// each element logs to arrays/<batch>-<array id>_<index>.log. Both get
// --parsable, --no-requeue, the job name, the common options of the settings
// (CommonSbatchArgs) and --chdir=<spool>; with dependencies,
// --dependency=afterany:<ids>.
//
// Thread-safe (RunSbatch blocks for the command, up to 3 attempts).
#ifndef GAGA_SERVER_SLURM_SBATCH_COMMAND_H_
#define GAGA_SERVER_SLURM_SBATCH_COMMAND_H_

#include <filesystem>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "server/slurm/slurm_settings.h"
#include "server/spool/spool.h"

namespace gaga {

struct SbatchJob {
  std::string job_name;                 // --job-name
  std::string task_id;                  // a single task (batch empty)
  std::string batch;                    // an array over arrays/<batch>.tasks ("" = a single task)
  std::vector<int> indices;             // the array's indices, sorted (batch only)
  std::vector<std::string> depends_on;  // Slurm job ids it runs after (afterany)
};

// The argv of `sbatch` for `job`.
std::vector<std::string> SbatchCommand(const SlurmSettings& settings, const Spool& spool, const SbatchJob& job);

// The Slurm log of a task whose Slurm job is `master` (the array's id for an
// element): tasks/<task_id>/slurm-<master>.log, or for element `index` of
// `batch`, arrays/<batch>-<master>_<index>.log.
std::filesystem::path SlurmLogPath(const Spool& spool, const std::string& task_id, const std::string& batch,
                                   const std::string& master, int index);

// Runs `args` (SbatchCommand); while the controller does not answer, twice
// more after 1 s and 2 s. The job id sbatch printed; else FAILED_PRECONDITION
// when sbatch cannot be run, SbatchError's status for a refusal or an outage
// that lasted, INTERNAL when it printed no job id.
absl::StatusOr<std::string> RunSbatch(const SlurmSettings& settings, const std::vector<std::string>& args);

}  // namespace gaga

#endif  // GAGA_SERVER_SLURM_SBATCH_COMMAND_H_
