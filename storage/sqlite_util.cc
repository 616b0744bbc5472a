#include "storage/sqlite_util.h"

#include "absl/strings/str_cat.h"

namespace gaga::sqlite {

absl::StatusOr<sqlite3*> Open(const std::string& path, const char* what, int busy_timeout_ms) {
  sqlite3* db = nullptr;
  if (sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_FULLMUTEX, nullptr) !=
      SQLITE_OK) {
    const std::string msg = db ? sqlite3_errmsg(db) : "out of memory";
    sqlite3_close(db);
    return absl::UnavailableError(absl::StrCat(what, ": cannot open database '", path, "': ", msg));
  }
  sqlite3_busy_timeout(db, busy_timeout_ms);
  return db;
}

absl::Status Exec(sqlite3* db, const char* sql, const char* what) {
  char* err = nullptr;
  if (sqlite3_exec(db, sql, nullptr, nullptr, &err) != SQLITE_OK) {
    const std::string msg = err ? err : "unknown error";
    sqlite3_free(err);
    return absl::InternalError(absl::StrCat(what, ": ", msg));
  }
  return absl::OkStatus();
}

}  // namespace gaga::sqlite
