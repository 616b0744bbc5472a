// Small RAII helpers over the SQLite C API shared by storage/ (internal).
// Not thread-safe by themselves; callers serialize use of a connection.
#ifndef GAGA_STORAGE_SQLITE_UTIL_H_
#define GAGA_STORAGE_SQLITE_UTIL_H_

#include <sqlite3.h>

#include <cstdint>
#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace gaga::sqlite {

// Opens (creating) a database file; `what` prefixes error messages. With
// `read_only`, opens an existing file for reading only (SQLITE_OPEN_READONLY;
// every write then fails with SQLITE_READONLY). SQLite itself falls back to
// a read-only connection when the file cannot be opened for writing (its mode
// or its file system): ReadOnly() tells. A read-only open that cannot read
// (a full disk gives no room for the WAL index) of a file with no WAL content
// reads the file as immutable (no locking: only while nothing writes it).
absl::StatusOr<sqlite3*> Open(const std::string& path, const char* what, int busy_timeout_ms,
                              bool read_only = false);

// True when the connection's main database cannot be written.
bool ReadOnly(sqlite3* db);

// The canonical status of a failed SQLite call `rc` on `db` (read
// sqlite3_extended_errcode and sqlite3_system_errno before anything else runs
// on the connection), its message "<what>: <SQLite's message>" plus, for a
// fault of the disk, what it means:
//   - SQLITE_FULL, or an I/O or read-only error while the disk has under
//     1 MiB free, or
//     the file (or its WAL) is at the process's file size limit (ulimit -f),
//     or errno says ENOSPC, EDQUOT or EFBIG: RESOURCE_EXHAUSTED, "the disk
//     holding FILE is full (N KiB free)" or "the database FILE has reached
//     the file size limit (ulimit -f, N bytes)";
//   - SQLITE_READONLY: UNAVAILABLE, "the database FILE is read-only";
//   - any other SQLITE_IOERR, SQLITE_CANTOPEN: UNAVAILABLE, "I/O error on FILE";
//   - SQLITE_BUSY, SQLITE_LOCKED: UNAVAILABLE (retry);
//   - SQLITE_CORRUPT, SQLITE_NOTADB: DATA_LOSS;
//   - SQLITE_NOMEM: RESOURCE_EXHAUSTED;
//   - anything else: INTERNAL.
absl::Status Error(sqlite3* db, int rc, const std::string& what);
// The same for the last failed call on `db`.
absl::Status LastError(sqlite3* db, const std::string& what);

// True for the results Error() reports as a fault of the disk or the file
// (full, read-only, I/O error): writes fail until it is fixed.
bool IsDiskFault(sqlite3* db, int rc);

// How long a connection of the job, model and Slurm task stores waits for
// another writer of the same file (ms). The stage cache commits a large
// space (the reptile's 1.9 GB explored space) in one transaction of several
// seconds; a job's outcome must not be lost to it.
inline constexpr int kStoreBusyTimeoutMs = 120000;

// Runs one or more statements without results; errors as Error().
absl::Status Exec(sqlite3* db, const char* sql, const char* what);

// A prepared statement, finalized on scope exit. Bound text and blobs are
// copied (SQLITE_TRANSIENT) unless bound with BlobNoCopy.
class Stmt {
 public:
  Stmt(sqlite3* db, const char* sql) { rc_ = sqlite3_prepare_v2(db, sql, -1, &s_, nullptr); }
  ~Stmt() { sqlite3_finalize(s_); }
  Stmt(const Stmt&) = delete;
  Stmt& operator=(const Stmt&) = delete;
  bool ok() const { return rc_ == SQLITE_OK; }
  sqlite3_stmt* get() { return s_; }
  void Text(int i, const std::string& v) {
    sqlite3_bind_text(s_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT);
  }
  void Blob(int i, std::string_view v) { sqlite3_bind_blob64(s_, i, v.data(), v.size(), SQLITE_TRANSIENT); }
  // The caller keeps `v` alive until the statement has stepped.
  void BlobNoCopy(int i, std::string_view v) { sqlite3_bind_blob64(s_, i, v.data(), v.size(), SQLITE_STATIC); }
  void Int(int i, int64_t v) { sqlite3_bind_int64(s_, i, v); }
  void Null(int i) { sqlite3_bind_null(s_, i); }
  int Step() { return sqlite3_step(s_); }
  // Ready to step again, with no bindings.
  void Reset() {
    sqlite3_reset(s_);
    sqlite3_clear_bindings(s_);
  }
  std::string ColText(int i) {
    const unsigned char* t = sqlite3_column_text(s_, i);
    return t ? reinterpret_cast<const char*>(t) : "";
  }
  std::string ColBlob(int i) {
    const void* b = sqlite3_column_blob(s_, i);
    return b ? std::string(static_cast<const char*>(b), static_cast<size_t>(sqlite3_column_bytes(s_, i))) : "";
  }
  int64_t ColInt(int i) { return sqlite3_column_int64(s_, i); }

 private:
  sqlite3_stmt* s_ = nullptr;
  int rc_;
};

}  // namespace gaga::sqlite

#endif  // GAGA_STORAGE_SQLITE_UTIL_H_
