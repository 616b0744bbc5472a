#include "storage/backup.h"

#include <fcntl.h>
#include <sqlite3.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>

#include "absl/strings/str_cat.h"
#include "storage/sqlite_util.h"

namespace gaga {
namespace {

namespace fs = std::filesystem;

// Closes a connection on scope exit.
struct Conn {
  sqlite3* db = nullptr;
  ~Conn() { sqlite3_close(db); }
};

absl::Status FsyncPath(const std::string& path, bool directory) {
  const int fd = ::open(path.c_str(), (directory ? O_RDONLY | O_DIRECTORY : O_RDWR) | O_CLOEXEC);
  if (fd < 0) return absl::UnavailableError(absl::StrCat("backup: cannot open '", path, "' to sync it"));
  const int rc = ::fsync(fd);
  ::close(fd);
  if (rc != 0) return absl::UnavailableError(absl::StrCat("backup: fsync of '", path, "' failed"));
  return absl::OkStatus();
}

std::string JournalMode(sqlite3* db) {
  sqlite::Stmt st(db, "PRAGMA journal_mode");
  return st.ok() && st.Step() == SQLITE_ROW ? st.ColText(0) : "";
}

absl::Status Verify(const std::string& path) {
  Conn c;
  if (sqlite3_open_v2(path.c_str(), &c.db, SQLITE_OPEN_READWRITE, nullptr) != SQLITE_OK) {
    return absl::DataLossError(absl::StrCat("backup: cannot open the copy '", path, "'"));
  }
  sqlite::Stmt st(c.db, "PRAGMA quick_check");
  if (!st.ok() || st.Step() != SQLITE_ROW) {
    return absl::DataLossError(absl::StrCat("backup: quick_check of '", path, "': ", sqlite3_errmsg(c.db)));
  }
  const std::string verdict = st.ColText(0);
  if (verdict != "ok") return absl::DataLossError(absl::StrCat("backup: quick_check of the copy: ", verdict));
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<BackupReport> BackupDatabase(const std::string& source, const std::string& destination,
                                            const BackupOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  if (source.empty()) return absl::InvalidArgumentError("backup: --db: empty path");
  if (destination.empty()) return absl::InvalidArgumentError("backup: --to: empty path");
  std::error_code ec;
  if (!fs::is_regular_file(source, ec)) {
    return absl::NotFoundError(absl::StrCat("backup: --db: no database file '", source, "'"));
  }
  if (fs::exists(destination, ec) && fs::equivalent(source, destination, ec)) {
    return absl::InvalidArgumentError("backup: --to: the destination is the source database");
  }
  if (options.pages_per_step <= 0) return absl::InvalidArgumentError("backup: pages_per_step must be positive");

  Conn src;
  if (sqlite3_open_v2(source.c_str(), &src.db, SQLITE_OPEN_READWRITE, nullptr) != SQLITE_OK) {
    return absl::UnavailableError(
        absl::StrCat("backup: --db: cannot open '", source, "': ", src.db ? sqlite3_errmsg(src.db) : "no memory"));
  }
  sqlite3_busy_timeout(src.db, options.busy_timeout_ms);
  const std::string partial = destination + ".partial";
  fs::remove(partial, ec);
  fs::remove(partial + "-journal", ec);
  Conn dst;
  if (sqlite3_open_v2(partial.c_str(), &dst.db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, nullptr) != SQLITE_OK) {
    return absl::UnavailableError(absl::StrCat("backup: --to: cannot create '", partial, "'"));
  }
  auto fail = [&](absl::Status s) {
    sqlite3_close(dst.db);
    dst.db = nullptr;
    fs::remove(partial, ec);
    fs::remove(partial + "-journal", ec);
    return s;
  };

  BackupReport report;
  // A WAL source: one snapshot for the whole copy, writers never wait.
  report.snapshot = JournalMode(src.db) == "wal";
  if (report.snapshot) {
    if (absl::Status s = sqlite::Exec(src.db, "BEGIN; SELECT COUNT(*) FROM sqlite_schema;", "backup: snapshot");
        !s.ok()) {
      return fail(s);
    }
  }
  sqlite3_backup* b = sqlite3_backup_init(dst.db, "main", src.db, "main");
  if (!b) return fail(absl::UnavailableError(absl::StrCat("backup: init: ", sqlite3_errmsg(dst.db))));
  int restarts = 0;
  int64_t last_remaining = -1;
  auto busy_since = std::chrono::steady_clock::now();
  int rc = SQLITE_OK;
  while (true) {
    rc = sqlite3_backup_step(b, options.pages_per_step);
    ++report.steps;
    const int64_t remaining = sqlite3_backup_remaining(b), total = sqlite3_backup_pagecount(b);
    if (options.on_progress) options.on_progress(total - remaining, total);
    if (rc == SQLITE_DONE) break;
    if (rc == SQLITE_OK) {
      // More left than after the last step: a writer changed the source and
      // SQLite started over (rollback-journal sources only).
      if (last_remaining >= 0 && remaining > last_remaining && ++restarts > options.max_restarts) {
        rc = SQLITE_BUSY;
        break;
      }
      last_remaining = remaining;
      busy_since = std::chrono::steady_clock::now();
      if (!report.snapshot && options.pause_ms > 0) sqlite3_sleep(options.pause_ms);
      continue;
    }
    if (rc == SQLITE_BUSY || rc == SQLITE_LOCKED) {
      if (std::chrono::steady_clock::now() - busy_since > std::chrono::milliseconds(options.busy_timeout_ms)) break;
      sqlite3_sleep(10);
      continue;
    }
    break;  // a real error
  }
  const int finish_rc = sqlite3_backup_finish(b);
  if (report.snapshot) (void)sqlite::Exec(src.db, "COMMIT", "backup: snapshot");
  if (rc != SQLITE_DONE) {
    if (rc == SQLITE_BUSY || rc == SQLITE_LOCKED) {
      return fail(absl::DeadlineExceededError(
          absl::StrCat("backup: the source stayed busy (", restarts, " restarts); try again or raise the timeout")));
    }
    return fail(absl::UnavailableError(absl::StrCat("backup: step: ", sqlite3_errstr(rc))));
  }
  if (finish_rc != SQLITE_OK) {
    return fail(absl::UnavailableError(absl::StrCat("backup: finish: ", sqlite3_errmsg(dst.db))));
  }
  {
    sqlite::Stmt st(dst.db, "PRAGMA page_count");
    if (st.ok() && st.Step() == SQLITE_ROW) report.pages = st.ColInt(0);
  }
  sqlite3_close(dst.db);
  dst.db = nullptr;
  if (options.verify) {
    if (absl::Status s = Verify(partial); !s.ok()) return fail(s);
  }
  if (absl::Status s = FsyncPath(partial, false); !s.ok()) return fail(s);
  fs::rename(partial, destination, ec);
  if (ec) return fail(absl::UnavailableError(absl::StrCat("backup: --to: cannot rename onto '", destination, "': ",
                                                          ec.message())));
  fs::path dir = fs::path(destination).parent_path();
  if (dir.empty()) dir = ".";
  if (absl::Status s = FsyncPath(dir.string(), true); !s.ok()) return s;
  report.bytes = static_cast<int64_t>(fs::file_size(destination, ec));
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return report;
}

}  // namespace gaga
