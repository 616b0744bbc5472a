// The Slurm command-line tools as the executor uses them (sbatch, squeue,
// scancel, scontrol): running a command with captured output and a timeout,
// and the pure parsing of their outputs. Accounting may be off (no sacct):
// squeue and `scontrol show job` see a job only while slurmctld remembers it
// (MinJobAge after it ends), so callers treat "not listed" as "ended".
//
// Thread safety: all functions are thread-safe (RunCommand forks a child
// with posix_spawn; the child gets default signal dispositions and an empty
// signal mask, whatever the calling thread blocks).
#ifndef GAGA_SERVER_SLURM_COMMANDS_H_
#define GAGA_SERVER_SLURM_COMMANDS_H_

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace gaga {

struct CommandResult {
  int exit_code = 0;  // 128 + signal when killed (also by the timeout)
  std::string out, err;
};

// Runs argv[0] (looked up in PATH) to completion, capturing stdout and
// stderr; kills it (SIGKILL) after `timeout_ms`. UNAVAILABLE when it cannot
// be started; a non-zero exit is not an error here.
absl::StatusOr<CommandResult> RunCommand(const std::vector<std::string>& argv, int timeout_ms = 60000);

// The full path of `command` in PATH, or nullopt.
std::optional<std::string> FindInPath(const std::string& command);

// `s` quoted for /bin/sh (single quotes).
std::string ShellQuote(const std::string& s);

// The job id `sbatch --parsable` printed ("123" or "123;cluster"), or
// INTERNAL when the output holds none.
absl::StatusOr<std::string> ParseSbatchJobId(const std::string& out);

// One line of `squeue -h -r -t all -o '%i|%T|%r|%N'`.
struct SqueueEntry {
  std::string state;   // PENDING, RUNNING, COMPLETING, COMPLETED, FAILED, CANCELLED, ...
  std::string reason;  // Priority, Resources, Dependency, None, ...
  std::string node;    // empty while pending
};
// By job id ("123", or "123_4" for an array element). Malformed lines are skipped.
std::map<std::string, SqueueEntry> ParseSqueue(const std::string& out);

// True for a state in which the job will not run (again) by itself:
// COMPLETED, FAILED, CANCELLED, TIMEOUT, NODE_FAIL, PREEMPTED, BOOT_FAIL,
// DEADLINE, OUT_OF_MEMORY, REVOKED, SPECIAL_EXIT.
bool IsTerminalSlurmState(const std::string& state);

// "Key=Value" fields of `scontrol show job ID` (JobState, Reason, ExitCode, ...).
std::map<std::string, std::string> ParseScontrolFields(const std::string& out);

// Array index lists for `sbatch --array`: {0,1,2,5,7,8} -> "0-2,5,7-8".
std::string CompactIndexList(const std::vector<int>& sorted_indices);

// The job id of an array element's whole array ("123_4" -> "123"; "123" -> "123").
std::string MasterId(const std::string& slurm_id);

// A command's output without leading newlines and spaces and without
// trailing newlines, spaces and carriage returns.
std::string TrimOutput(std::string s);

// True when `haystack` holds `needle`, ignoring ASCII case.
bool ContainsNoCase(const std::string& haystack, const char* needle);

// True when a Slurm command's error output says the controller did not
// answer (unreachable, timed out, refused): an outage to retry, not a refusal.
bool ControllerDown(const std::string& err);

}  // namespace gaga

#endif  // GAGA_SERVER_SLURM_COMMANDS_H_
