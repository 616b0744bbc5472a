// What the Slurm executor reads of a task besides its outcome and result
// (server/spool/spool.h): progress.json, the tail of its Slurm log, and the
// stage names a task reports, as the job manager wants them.
//
// Pure reads of small files; thread-safe.
#ifndef GAGA_SERVER_SLURM_TASK_FILES_H_
#define GAGA_SERVER_SLURM_TASK_FILES_H_

#include <filesystem>
#include <string>

namespace gaga {

// The last `n` non-empty lines of a (small) log file, each trimmed and cut to
// 300 characters, joined with " | "; "" when it cannot be read.
std::string LogTail(const std::filesystem::path& path, int n);

// progress.json: {"stage": ..., "fraction": ...}; false when absent,
// unreadable or without a stage (then `stage` and `fraction` are untouched).
bool ReadProgress(const std::filesystem::path& path, std::string* stage, double* fraction);

// `s` as a stage name with static storage (the job manager keeps the
// pointer's text): every stage RunJob reports through on_stage, bipedal
// (refine included) and quadrupedal, so a Slurm task's progress moves
// through the same stages as a local job's; nullptr for any other text.
const char* StageLiteral(const std::string& s);

}  // namespace gaga

#endif  // GAGA_SERVER_SLURM_TASK_FILES_H_
