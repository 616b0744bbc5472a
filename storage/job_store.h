// Durable job records in SQLite: the job resource (opaque serialized bytes
// owned by the server), its indexed fields, its result and its exports.
// Every write is its own transaction (BEGIN IMMEDIATE), so a record written
// here survives a crash of the process right after.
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
};

class JobStore {
 public:
  static absl::StatusOr<std::unique_ptr<JobStore>> Open(const std::string& path);
  ~JobStore();
  JobStore(const JobStore&) = delete;
  JobStore& operator=(const JobStore&) = delete;

  // Inserts a new job and sets row->seq. ALREADY_EXISTS if the request_id is taken.
  absl::Status Insert(JobRow* row);
  // Replaces the state and serialized resource of an existing job.
  absl::Status Update(const std::string& id, int state, const std::string& job);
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

 private:
  explicit JobStore(sqlite3* db) : db_(db) {}
  absl::Status Exec(const char* sql);
  std::mutex mu_;
  sqlite3* db_;
};

}  // namespace gaga

#endif  // GAGA_STORAGE_JOB_STORE_H_
