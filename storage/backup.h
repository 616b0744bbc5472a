// Online backup of a gaga-server SQLite file (job records and stage cache)
// through SQLite's backup API, safe while the server runs.
//
//   - The source is opened read/write but never created or modified. When it
//     is in WAL mode (as the server leaves it), the copy reads one consistent
//     snapshot inside a read transaction: writers go on committing to the WAL
//     during the whole backup and never wait for it (WAL only grows until
//     the backup ends, since a checkpoint cannot pass the snapshot). In a
//     rollback-journal file the copy releases its lock between steps and
//     SQLite restarts it if a writer got in.
//   - Pages are copied `pages_per_step` at a time (sqlite3_backup_step), so
//     no lock is held for longer than one step.
//   - The copy goes to "<destination>.partial", is checked with PRAGMA
//     quick_check (unless verify is false), fsynced, and renamed onto
//     `destination`: a reader never sees a half-written backup, and a failed
//     backup leaves an older file at `destination` untouched.
//
// Errors: NOT_FOUND (no source file), INVALID_ARGUMENT (destination equals the
// source, or an empty path), UNAVAILABLE (cannot open or write), DATA_LOSS (the
// copy failed its check), DEADLINE_EXCEEDED (source busy or restarted for
// longer than busy_timeout_ms / max_restarts).
//
// Thread safety: a free function; concurrent backups of the same source are fine.
#ifndef GAGA_STORAGE_BACKUP_H_
#define GAGA_STORAGE_BACKUP_H_

#include <cstdint>
#include <functional>
#include <string>

#include "absl/status/statusor.h"

namespace gaga {

struct BackupOptions {
  int pages_per_step = 1024;     // 16 MiB per step at the server's 16 KiB pages
  int busy_timeout_ms = 30000;   // give up when the source stays locked this long
  int max_restarts = 100;        // rollback-journal sources only
  int pause_ms = 2;              // between steps on a rollback-journal source, to let writers in
  bool verify = true;            // PRAGMA quick_check on the copy before it is renamed into place
  // Optional: called after every step with pages copied so far and the total.
  std::function<void(int64_t done, int64_t total)> on_progress;
};

struct BackupReport {
  int64_t pages = 0;        // pages in the copy
  int64_t bytes = 0;        // size of the backup file
  int steps = 0;            // sqlite3_backup_step calls
  bool snapshot = false;    // true: copied one WAL snapshot in a read transaction
  double seconds = 0;
};

absl::StatusOr<BackupReport> BackupDatabase(const std::string& source, const std::string& destination,
                                            const BackupOptions& options = {});

}  // namespace gaga

#endif  // GAGA_STORAGE_BACKUP_H_
