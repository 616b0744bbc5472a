#include "server/slurm/sbatch_command.h"

#include <chrono>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"

namespace gaga {

namespace fs = std::filesystem;

std::vector<std::string> SbatchCommand(const SlurmSettings& settings, const Spool& spool, const SbatchJob& job) {
  const std::string root = spool.root().string();
  std::vector<std::string> args = {"sbatch", "--parsable", "--no-requeue", "--job-name=" + job.job_name};
  for (std::string& a : CommonSbatchArgs(settings)) args.push_back(std::move(a));
  args.push_back("--chdir=" + root);
  std::string wrap = absl::StrCat("exec ", ShellQuote(settings.worker), " task --spool ", ShellQuote(root));
  if (job.batch.empty()) {
    args.push_back("--output=" + (spool.TaskDir(job.task_id) / "slurm-%j.log").string());
    absl::StrAppend(&wrap, " --task ", ShellQuote(job.task_id));
  } else {
    args.push_back(absl::StrCat("--array=", CompactIndexList(job.indices), "%", settings.array_limit));
    args.push_back("--output=" + (spool.root() / "arrays" / (job.batch + "-%A_%a.log")).string());
    absl::StrAppend(&wrap, " --task-list ", ShellQuote((spool.root() / "arrays" / (job.batch + ".tasks")).string()));
  }
  if (!job.depends_on.empty()) args.push_back("--dependency=afterany:" + absl::StrJoin(job.depends_on, ":"));
  args.push_back("--wrap=" + wrap);
  return args;
}

fs::path SlurmLogPath(const Spool& spool, const std::string& task_id, const std::string& batch,
                      const std::string& master, int index) {
  return batch.empty() ? spool.TaskDir(task_id) / absl::StrCat("slurm-", master, ".log")
                       : spool.root() / "arrays" / absl::StrCat(batch, "-", master, "_", index, ".log");
}

absl::StatusOr<std::string> RunSbatch(const SlurmSettings& settings, const std::vector<std::string>& args) {
  absl::StatusOr<CommandResult> r = absl::UnknownError("not run");
  absl::Status error;
  for (int attempt = 0; attempt < 3; ++attempt) {
    if (attempt > 0) std::this_thread::sleep_for(std::chrono::seconds(attempt));
    r = RunCommand(args, settings.command_timeout_ms);
    if (!r.ok()) {
      error = absl::FailedPreconditionError(absl::StrCat("executor slurm: ", r.status().message()));
      break;
    }
    if (r->exit_code == 0) {
      error = absl::OkStatus();
      break;
    }
    error = SbatchError(settings, *r);
    if (error.code() != absl::StatusCode::kUnavailable) break;  // a refusal, not an outage: do not repeat
  }
  if (!error.ok()) return error;
  return ParseSbatchJobId(r->out);
}

}  // namespace gaga
