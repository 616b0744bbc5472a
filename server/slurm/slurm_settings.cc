#include "server/slurm/slurm_settings.h"

#include <cctype>

#include "absl/strings/str_cat.h"

namespace gaga {

absl::Status ValidateSlurmSettings(const SlurmSettings& s) {
  if (s.spool.empty()) {
    return absl::FailedPreconditionError(
        "slurm-spool: the spool directory is not set (executor = slurm needs a directory on the shared filesystem)");
  }
  if (s.worker.empty() || s.worker.front() != '/') {
    return absl::FailedPreconditionError(absl::StrCat(
        "slurm-worker: '", s.worker, "' is not an absolute path (gaga-server's path on the compute nodes)"));
  }
  if (s.cpus_per_task < 1) return absl::FailedPreconditionError("slurm-cpus-per-task: must be at least 1");
  if (s.array_limit < 1) return absl::FailedPreconditionError("slurm-array-limit: must be at least 1");
  if (s.retries < 0) return absl::FailedPreconditionError("slurm-retries: must be at least 0");
  if (s.poll_ms < 10) return absl::FailedPreconditionError("slurm-poll-ms: must be at least 10");
  if (s.time_limit.empty()) return absl::FailedPreconditionError("slurm-time: the time limit is not set");
  for (const std::string* v : {&s.partition, &s.account, &s.time_limit}) {
    for (char c : *v) {
      if (std::isspace(static_cast<unsigned char>(c)) || c == '\'' || c == '"') {
        const char* name = v == &s.partition ? "slurm-partition" : v == &s.account ? "slurm-account" : "slurm-time";
        return absl::FailedPreconditionError(absl::StrCat(name, ": '", *v, "' has spaces or quotes"));
      }
    }
  }
  return absl::OkStatus();
}

std::vector<std::string> CommonSbatchArgs(const SlurmSettings& settings) {
  std::vector<std::string> a;
  if (!settings.partition.empty()) a.push_back("--partition=" + settings.partition);
  if (!settings.account.empty()) a.push_back("--account=" + settings.account);
  a.push_back("--time=" + settings.time_limit);
  a.push_back(absl::StrCat("--cpus-per-task=", settings.cpus_per_task));
  return a;
}

absl::Status SbatchError(const SlurmSettings& settings, const CommandResult& r) {
  std::string err = TrimOutput(r.err.empty() ? r.out : r.err);
  for (size_t at; (at = err.find('\n')) != std::string::npos;) err.replace(at, 1, "; ");
  if (ControllerDown(err)) {
    return absl::UnavailableError(absl::StrCat("executor slurm: the Slurm controller does not answer: ", err));
  }
  struct Rule {
    const char* needle;
    const char* setting;
    const std::string* value;
  };
  const std::string cpus = std::to_string(settings.cpus_per_task);
  const Rule rules[] = {{"partition", "slurm-partition", &settings.partition},
                        {"account", "slurm-account", &settings.account},
                        {"time limit", "slurm-time", &settings.time_limit},
                        {"--time", "slurm-time", &settings.time_limit},
                        {"node configuration is not available", "slurm-cpus-per-task", &cpus},
                        {"processors", "slurm-cpus-per-task", &cpus},
                        {"cpus", "slurm-cpus-per-task", &cpus},
                        {"array", "slurm-array-limit", nullptr}};
  for (const Rule& rule : rules) {
    if (!ContainsNoCase(err, rule.needle)) continue;
    const std::string value = rule.value ? *rule.value : std::to_string(settings.array_limit);
    return absl::FailedPreconditionError(absl::StrCat(rule.setting, ": sbatch refused the job (", rule.setting,
                                                      " = '", value, "'): ", err));
  }
  return absl::FailedPreconditionError(absl::StrCat(
      "executor slurm: sbatch refused the job: ", err, " (settings: slurm-partition '", settings.partition,
      "', slurm-account '", settings.account, "', slurm-time '", settings.time_limit, "', slurm-cpus-per-task ",
      settings.cpus_per_task, ")"));
}

}  // namespace gaga
