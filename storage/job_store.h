// Durable job records in SQLite: the job resource (opaque serialized bytes
// owned by the server), its indexed fields, its attempt count, its result and
// its exports. Every write is its own transaction (BEGIN IMMEDIATE), so a
// record written here survives a crash of the process right after.
//
// Faults of the disk: a write that fails because the disk is full, the file
// is read-only or the disk reports an I/O error returns RESOURCE_EXHAUSTED or
// UNAVAILABLE saying so (storage/sqlite_util.h) and is remembered as the
// store's write_fault() until a later write (or Probe) succeeds, so the
// server can report it and stop taking work that it could not record.
//
// Schema: table `jobs` (attempts added to files made before it existed, with
// 0 for every job), `job_exports`, and `write_probe` (one row at most, for
// Probe). A file opened read-only, or one SQLite could open for reading only,
// is not migrated; its jobs read as having 0 attempts.
//
// Thread safety: all methods are thread-safe (one connection behind a mutex).
#ifndef GAGA_STORAGE_JOB_STORE_H_
#define GAGA_STORAGE_JOB_STORE_H_

#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

struct sqlite3;

namespace gaga {

struct JobRow {
  std::string id;
  int64_t seq = 0;           // insertion order, assigned by Insert
  std::string request_id;    // may be empty
  int state = 0;             // the server's enum value
  std::string model;
  int priority = 0;
  std::string job;           // serialized job resource
  // Runs started and not ended by the server since the last count reset:
  // Update(..., kStarted) adds one before a run, kReturned takes one off when
  // the run was handed back (a shutdown), so what remains counts runs the
  // process died in.
  int attempts = 0;
};

class JobStore {
 public:
  // Opens (creating and migrating) the job tables in the SQLite file at
  // `path`; with `read_only`, an existing file without writing to it, and
  // write_fault() then reports `cause` (why it was opened so; OK: the file is
  // read-only), as it does when SQLite could open the file for reading only.
  static absl::StatusOr<std::unique_ptr<JobStore>> Open(const std::string& path, bool read_only = false,
                                                        const absl::Status& cause = absl::OkStatus());
  ~JobStore();
  JobStore(const JobStore&) = delete;
  JobStore& operator=(const JobStore&) = delete;

  // Inserts a new job and sets row->seq. ALREADY_EXISTS if the request_id is taken.
  absl::Status Insert(JobRow* row);
  // How an Update changes the attempt count.
  enum class Attempt { kKeep, kStarted, kReturned };
  // Replaces the state and serialized resource of an existing job, and its
  // attempt count as `attempt` says (kReturned never goes below 0).
  absl::Status Update(const std::string& id, int state, const std::string& job, Attempt attempt = Attempt::kKeep);
  // Stores the result and exports together with the final record.
  absl::Status Finish(const std::string& id, int state, const std::string& job, const std::string& result,
                      const std::vector<std::pair<std::string, std::string>>& exports);
  absl::StatusOr<std::optional<JobRow>> Get(const std::string& id);
  absl::StatusOr<std::optional<JobRow>> FindByRequestId(const std::string& request_id);
  // Newest first, seq < before_seq (0: no bound), optional filters (state 0 and
  // empty model match everything).
  absl::StatusOr<std::vector<JobRow>> List(int64_t before_seq, int limit, int state, const std::string& model);
  // Jobs in any of `states`, oldest first (for restart).
  absl::StatusOr<std::vector<JobRow>> WithStates(const std::vector<int>& states);
  absl::StatusOr<std::optional<std::string>> Result(const std::string& id);
  absl::StatusOr<std::optional<std::string>> ExportData(const std::string& id, const std::string& name);
  // Removes the job, its result and exports; false if absent.
  absl::StatusOr<bool> Delete(const std::string& id);

  // Writes (and commits) `bytes` bytes into write_probe and removes them
  // again: whether the database takes a write now. Its status as a write's.
  absl::Status Probe(int64_t bytes = 64 << 10);
  // The disk fault of the last write (full, read-only, I/O error), OK when
  // the last write succeeded or failed for another reason.
  absl::Status write_fault() const;
  // True when the connection cannot write at all (opened read-only, or the
  // file could only be opened for reading).
  bool read_only() const { return read_only_; }

 private:
  JobStore(sqlite3* db, bool read_only) : db_(db), read_only_(read_only) {}
  absl::Status Migrate();
  absl::Status Exec(const char* sql);
  // The status of a failed write step `rc` (rolling back `in_transaction`),
  // remembered when it is a disk fault. Requires mu_.
  absl::Status WriteError(int rc, const char* what, bool in_transaction);
  // Records the outcome of a write; returns it. Requires mu_.
  absl::Status Track(absl::Status s);
  absl::StatusOr<std::optional<JobRow>> GetWhere(const char* column, const std::string& value);
  std::string RowColumns() const;

  mutable std::mutex mu_;
  sqlite3* db_;
  bool read_only_;
  bool has_attempts_ = true;  // false: a read-only file made before the column
  mutable std::mutex fault_mu_;  // guards fault_ (never held with a wait on SQLite)
  absl::Status fault_;
};

}  // namespace gaga

#endif  // GAGA_STORAGE_JOB_STORE_H_
