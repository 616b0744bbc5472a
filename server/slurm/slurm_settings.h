// The Slurm executor's settings (`serve --executor slurm` flags and config
// keys, deploy/gaga-server.example.toml), what can be checked about them
// without Slurm, the sbatch options they give every submission, and how an
// sbatch refusal is reported: as the setting it names.
//
// Pure functions on values; thread-safe.
#ifndef GAGA_SERVER_SLURM_SETTINGS_H_
#define GAGA_SERVER_SLURM_SETTINGS_H_

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "server/slurm/slurm_commands.h"

namespace gaga {

// The settings, by their serve flag / config key (deploy/gaga-server.example.toml).
struct SlurmSettings {
  std::string partition;                // slurm-partition: sbatch --partition ("" = the cluster's default)
  std::string account;                  // slurm-account: sbatch --account ("" = the user's default)
  std::string time_limit = "01:00:00";  // slurm-time: sbatch --time, per task
  int cpus_per_task = 1;                // slurm-cpus-per-task: sbatch --cpus-per-task, and the task's threads
  std::string worker;                   // slurm-worker: gaga-server's absolute path on the compute nodes
  std::string spool;                    // slurm-spool: the spool directory (shared filesystem)
  int array_limit = 16;                 // slurm-array-limit: the %N of --array (elements running at once)
  int retries = 2;                      // slurm-retries: resubmissions of a task that ended without an outcome
  int poll_ms = 1000;                   // slurm-poll-ms: squeue / outcome poll interval, milliseconds
  // Not flags: how long a task Slurm no longer runs may go without an outcome
  // before it counts as lost (shared filesystems show files late), and the
  // timeout of one Slurm command.
  double lost_grace_seconds = 3;
  int command_timeout_ms = 60000;
};

// Reads the settings' values that can be checked without Slurm (positive
// numbers, an absolute worker path, a spool path); FAILED_PRECONDITION naming
// the setting. SlurmExecutor::Create calls it first.
absl::Status ValidateSlurmSettings(const SlurmSettings& settings);

// The sbatch options every submission carries: --partition and --account
// (when set), --time and --cpus-per-task.
std::vector<std::string> CommonSbatchArgs(const SlurmSettings& settings);

// The error of an sbatch that exited non-zero (`r`): UNAVAILABLE when the
// controller did not answer; else FAILED_PRECONDITION naming the setting
// Slurm's message points at (slurm-partition, slurm-account, slurm-time,
// slurm-cpus-per-task, slurm-array-limit) with its value, or listing them all.
absl::Status SbatchError(const SlurmSettings& settings, const CommandResult& r);

}  // namespace gaga

#endif  // GAGA_SERVER_SLURM_SETTINGS_H_
