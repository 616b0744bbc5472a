// The Slurm spool: a directory on the cluster's shared filesystem through which
// gaga-server hands jobs to Slurm tasks and gets their results back, and the
// task side that runs one job from it (`gaga-server task`). deploy/README.md
// documents the layout for operators:
//
//   <spool>/tasks/<task-id>/spec.json       the job spec (proto JSON), written by the server
//   <spool>/tasks/<task-id>/progress.json   {"stage": ..., "fraction": ...}, rewritten about once a second
//   <spool>/tasks/<task-id>/exports/<name>  the exports (animation.csv, ...), written before the result
//   <spool>/tasks/<task-id>/result.pb       the gaga.v1.JobResult, binary protobuf
//   <spool>/tasks/<task-id>/outcome.json    the commit record, written last (see TaskOutcome)
//   <spool>/blobs/<cache-key>               stage outputs, content-addressed by their cache keys
//   <spool>/arrays/<name>.tasks             task ids of one `sbatch --array`, line i for index i
//   <spool>/models/<sha256>.textproto       an uploaded model, as the server resolved it (see WriteSpoolTask)
//
// Every file is written to a temporary name in the same directory, fsynced,
// renamed into place and its directory fsynced, so a reader (the server, or
// another task on another node) sees a file whole or not at all. A task whose
// outcome.json exists has finished; one without it did not (killed, node
// lost, cancelled) and may be run again: running a finished task again is a
// no-op that returns its outcome.
//
// A task spec names an uploaded model by its spool-relative path
// "models/<sha256>.textproto": the canonical text (protobuf text format of
// the resolved model, named with the name jobs use) of the model the server's
// registry resolved, content-addressed like the blobs; the task checks the
// file against the SHA-256 in its name and loads it, so it runs on the same
// Model as a local job. Built-in models stay named as submitted (every
// gaga-server embeds them).
//
// A blob file is a text header, a blank line, then the payload:
//   GAGA-SPOOL-BLOB 1
//   stage organize
//   key <64 hex>
//   parent <64 hex, or ->
//   bytes <payload length>
//   sha256 <64 hex of the payload>
//   engine <core/stage_keys.h kEngineVersion of the writer>
// A blob whose header does not match its name, stage or length, or whose
// payload fails its SHA-256, is reported (warning) and treated as absent: the
// task recomputes the stage and replaces the file.
//
// Thread safety: Spool is immutable after Open and its methods may be called
// concurrently (also from several processes on several nodes: writers of one
// blob key write identical bytes and the rename is atomic). SpoolStageStore is
// thread-safe.
#ifndef GAGA_SERVER_SPOOL_H_
#define GAGA_SERVER_SPOOL_H_

#include <atomic>
#include <filesystem>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "gaga/v1/job.pb.h"
#include "server/run/cache_keys.h"  // StageKeysForJob: the keys a task looks up first
#include "server/spec/job_spec.h"
#include "server/spec/model_registry.h"
#include "storage/stage_store.h"

namespace gaga {

// One stage output in the spool (the blob header).
struct SpoolBlobInfo {
  std::string stage;   // "explore" or "organize"
  std::string key;     // its cache key
  std::string parent;  // the key it was derived from, or empty
  int64_t bytes = 0;
  std::string sha256;
};

// What a finished task left (outcome.json).
struct TaskOutcome {
  std::string task_id;
  bool succeeded = false;
  // On failure: the absl code and message of the job's error (as
  // `gaga-server run` reports it).
  absl::StatusCode code = absl::StatusCode::kOk;
  std::string message;
  std::vector<std::string> exports;         // names under exports/
  std::vector<SpoolBlobInfo> new_blobs;     // stage outputs this task computed, explore before organize
  std::vector<std::pair<std::string, bool>> stages;  // (stage, cached) in run order
  std::string host;                         // node that ran it
  std::string slurm_job_id;                 // SLURM_JOB_ID, if any
  double seconds = 0;                       // wall time of the run
  std::string engine_version;
};

class Spool {
 public:
  // Opens a spool rooted at `root`, creating tasks/, blobs/ and arrays/ as
  // needed. FAILED_PRECONDITION naming `setting` (e.g. "--spool") when it is
  // not a directory or not writable.
  static absl::StatusOr<Spool> Open(const std::string& root, const std::string& setting = "--spool");

  const std::filesystem::path& root() const { return root_; }
  std::filesystem::path TaskDir(const std::string& task_id) const { return root_ / "tasks" / task_id; }
  std::filesystem::path BlobPath(const std::string& key) const { return root_ / "blobs" / key; }

  // Server side: writes tasks/<id>/spec.json (the proto JSON of `spec`).
  absl::Status WriteTaskSpec(const std::string& task_id, const v1::JobSpec& spec) const;
  // Server side: writes arrays/<name>.tasks (one id a line) and returns its path.
  absl::StatusOr<std::filesystem::path> WriteTaskList(const std::string& name,
                                                      const std::vector<std::string>& task_ids) const;

  // Server side: writes models/<sha256 of textproto>.textproto unless it is
  // there with this content, and returns the spool-relative reference
  // "models/<sha256>.textproto" a task spec names it by.
  absl::StatusOr<std::string> WriteModel(std::string_view textproto) const;

  // Writes a blob file atomically (the header is computed from `info` and `data`).
  absl::Status WriteBlob(const std::string& stage, const std::string& key, const std::string& parent,
                         std::string_view data) const;
  // The verified payload of a blob, or nullopt when absent or corrupt (a
  // corrupt blob is logged with the reason). `info` receives the header.
  absl::StatusOr<std::optional<std::string>> ReadBlob(const std::string& stage, const std::string& key,
                                                      SpoolBlobInfo* info = nullptr) const;

  // The outcome of a task, or nullopt while it has none. DATA_LOSS for an
  // unreadable outcome.json.
  absl::StatusOr<std::optional<TaskOutcome>> ReadOutcome(const std::string& task_id) const;
  absl::StatusOr<v1::JobResult> ReadResult(const std::string& task_id) const;
  absl::StatusOr<std::string> ReadExport(const std::string& task_id, const std::string& name) const;

 private:
  explicit Spool(std::filesystem::path root) : root_(std::move(root)) {}
  std::filesystem::path root_;
};

// Task ids and cache keys name files: INVALID_ARGUMENT naming `field` unless
// a task id is 1-128 of [A-Za-z0-9._-] not starting with '.', and a key is
// 64 lower-case hex digits.
absl::Status ValidateTaskId(const std::string& task_id, const std::string& field);
absl::Status ValidateCacheKey(const std::string& key, const std::string& field);

// Line `index` (0-based) of a task list file (arrays/<name>.tasks).
// OUT_OF_RANGE when the file has fewer lines.
absl::StatusOr<std::string> TaskIdFromList(const std::string& list_path, int64_t index);

// A StageStore over the spool's blobs/ for RunJob inside a task: Get reads
// and verifies a blob, Put writes one and records it as newly computed, Erase
// removes the file. Spool I/O errors never fail the job: a blob that cannot be
// read is computed, one that cannot be written is only not shared (both
// logged). Not owned: `spool` outlives the store.
class SpoolStageStore : public StageStore {
 public:
  explicit SpoolStageStore(const Spool* spool) : spool_(spool) {}
  absl::StatusOr<std::optional<std::string>> Get(const std::string& stage, const std::string& key) override;
  absl::Status Put(const std::string& stage, const std::string& key, const std::string& parent_key,
                   std::string_view blob) override;
  absl::StatusOr<bool> Erase(const std::string& key) override;
  // Blobs written by Put, in order.
  std::vector<SpoolBlobInfo> written() const;

 private:
  const Spool* spool_;
  mutable std::mutex mu_;
  std::vector<SpoolBlobInfo> written_;
};

// Server side: copies the stage outputs `job` needs from `cache` (those it
// holds) into the spool, skipping keys already there; returns how many were
// written. Reads through StageStore::Get, so they count as cache hits.
absl::StatusOr<int> PlaceStageBlobs(StageStore& cache, const ResolvedJob& job, const Spool& spool);

// Server side: stores the blobs a task computed (outcome.new_blobs, in order)
// into `cache`; returns how many. A blob that is missing or corrupt in the
// spool, or that the cache refuses (over its size limit, say, or its parent
// not stored), is skipped with a warning (the cache only loses a reuse).
absl::StatusOr<int> IngestTaskBlobs(const Spool& spool, const TaskOutcome& outcome, StageStore& cache);

// Server side: writes task `task_id` for `spec` (as submitted; `job` is it
// resolved by `models`, as the job manager resolves it), as the Slurm executor
// submits every task:
//   - when `models` resolves spec.model to an uploaded model: its canonical
//     text as models/<sha256>.textproto (Spool::WriteModel), and spec.model
//     set to that reference;
//   - tasks/<id>/spec.json;
//   - with `cache` (may be null), the stage outputs `job` needs that the
//     cache holds (PlaceStageBlobs; a failure there is only logged).
// Returns the spec as written. Errors: the registry's (NOT_FOUND for a model
// deleted since), INVALID_ARGUMENT for a bad task id, the spool I/O error.
absl::StatusOr<v1::JobSpec> WriteSpoolTask(const Spool& spool, const std::string& task_id, const v1::JobSpec& spec,
                                           const ResolvedJob& job, const ModelRegistry& models, StageStore* cache);

struct TaskRunOptions {
  int threads = 0;                               // 0 = hardware concurrency
  const std::atomic<bool>* cancelled = nullptr;  // e.g. set by SIGTERM from scancel
};

// Runs task `task_id`: reads its spec.json, resolves it with ResolveJobSpec
// (model paths allowed: the spec was written by the server; a spooled model
// "models/<sha256>.textproto" is read from the spool and must match its
// SHA-256, else the task fails with NOT_FOUND or DATA_LOSS), runs RunJob
// with the spool's blobs as its stage store, and writes the exports, result.pb
// and outcome.json. Returns the outcome (also when the job failed: then
// succeeded is false and the outcome is written). A task that already has an
// outcome is not run again; its outcome is returned.
// Errors (no outcome written): INVALID_ARGUMENT for a bad task id, NOT_FOUND
// without spec.json, CANCELLED when `cancelled` was set, or the spool I/O error.
absl::StatusOr<TaskOutcome> RunSpoolTask(const Spool& spool, const std::string& task_id,
                                         const TaskRunOptions& options);

}  // namespace gaga

#endif  // GAGA_SERVER_SPOOL_H_
