#include "storage/sqlite_util.h"

#include <sys/resource.h>
#include <sys/statvfs.h>

#include <cerrno>
#include <cstdint>
#include <filesystem>

#include "absl/strings/str_cat.h"

namespace gaga::sqlite {
namespace {

std::string FileOf(sqlite3* db) {
  const char* f = db ? sqlite3_db_filename(db, "main") : nullptr;
  return f && *f ? f : "the database";
}

// Why a write of `file` found no room ("" when nothing says so): its file
// system is (nearly) full, or the file (or its WAL) is at the process's file
// size limit. SQLite reports ENOSPC as SQLITE_FULL but a file size limit or
// a quota as an I/O error whose errno it does not always keep, so the state
// is looked at directly.
std::string NoRoom(const std::string& file, int sys_errno) {
  std::error_code ec;
  std::filesystem::path path = std::filesystem::weakly_canonical(file, ec);  // where it is (symlinks followed)
  if (ec) path = file;
  struct statvfs fs {};
  const std::string dir = path.has_parent_path() ? path.parent_path().string() : ".";
  if (statvfs(dir.c_str(), &fs) == 0) {
    const uint64_t free_bytes = static_cast<uint64_t>(fs.f_bavail) * fs.f_frsize;
    if (free_bytes < (uint64_t{1} << 20)) {
      return absl::StrCat("the disk holding ", file, " is full (", free_bytes >> 10, " KiB free)");
    }
  }
  rlimit limit{};
  if (getrlimit(RLIMIT_FSIZE, &limit) == 0 && limit.rlim_cur != RLIM_INFINITY) {
    for (const char* suffix : {"", "-wal"}) {
      const std::uintmax_t size = std::filesystem::file_size(file + suffix, ec);
      if (!ec && size + (std::uintmax_t{1} << 20) > limit.rlim_cur) {
        return absl::StrCat("the database ", file, " has reached the file size limit (ulimit -f, ",
                            static_cast<uint64_t>(limit.rlim_cur), " bytes)");
      }
    }
  }
  if (sys_errno == ENOSPC || sys_errno == EDQUOT) return absl::StrCat("the disk holding ", file, " is full");
  if (sys_errno == EFBIG) return absl::StrCat("the database ", file, " has reached the file size limit");
  return "";
}

}  // namespace

absl::StatusOr<sqlite3*> Open(const std::string& path, const char* what, int busy_timeout_ms, bool read_only) {
  sqlite3* db = nullptr;
  const int flags = (read_only ? SQLITE_OPEN_READONLY : SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE) |
                    SQLITE_OPEN_FULLMUTEX;
  if (const int rc = sqlite3_open_v2(path.c_str(), &db, flags, nullptr); rc != SQLITE_OK) {
    const absl::Status s =
        db ? Error(db, rc, absl::StrCat(what, ": cannot open database '", path, "'"))
           : absl::ResourceExhaustedError(absl::StrCat(what, ": cannot open database '", path, "': out of memory"));
    sqlite3_close(db);
    // Not a fault of the disk: the path itself (a missing directory, say).
    if (s.code() == absl::StatusCode::kInternal) return absl::UnavailableError(s.message());
    return s;
  }
  sqlite3_busy_timeout(db, busy_timeout_ms);
  if (read_only && sqlite3_exec(db, "SELECT count(*) FROM sqlite_master", nullptr, nullptr, nullptr) != SQLITE_OK) {
    // A WAL file needs its -shm index, which a full disk may not give room
    // for. With no WAL content to miss, the file alone is the database:
    // read it as immutable (no locks, no -shm).
    std::error_code ec;
    const std::uintmax_t wal = std::filesystem::file_size(path + "-wal", ec);
    if (ec || wal == 0) {
      std::string uri = "file:";
      for (const char c : path) {
        if (c == '%' || c == '?' || c == '#') {
          absl::StrAppend(&uri, "%", absl::Hex(static_cast<unsigned char>(c), absl::kZeroPad2));
        } else {
          uri += c;
        }
      }
      uri += "?immutable=1";
      sqlite3* immutable = nullptr;
      if (sqlite3_open_v2(uri.c_str(), &immutable, SQLITE_OPEN_READONLY | SQLITE_OPEN_URI | SQLITE_OPEN_FULLMUTEX,
                          nullptr) == SQLITE_OK) {
        sqlite3_close(db);
        return immutable;
      }
      sqlite3_close(immutable);
    }
  }
  return db;
}

bool ReadOnly(sqlite3* db) { return sqlite3_db_readonly(db, "main") == 1; }

bool IsDiskFault(sqlite3*, int rc) {
  switch (rc & 0xff) {
    case SQLITE_FULL:
    case SQLITE_READONLY:
    case SQLITE_IOERR:
    case SQLITE_CANTOPEN:
      return true;
    default:
      return false;
  }
}

absl::Status Error(sqlite3* db, int rc, const std::string& what) {
  const std::string detail = absl::StrCat(what, ": ", db ? sqlite3_errmsg(db) : sqlite3_errstr(rc));
  const int primary = rc & 0xff;
  const int sys = db ? sqlite3_system_errno(db) : 0;
  // (A WAL database whose index cannot grow reports SQLITE_READONLY_* too.)
  if (primary == SQLITE_FULL || primary == SQLITE_IOERR || primary == SQLITE_CANTOPEN || primary == SQLITE_READONLY) {
    std::string no_room = NoRoom(FileOf(db), sys);
    if (primary == SQLITE_FULL && no_room.empty()) no_room = absl::StrCat("the disk holding ", FileOf(db), " is full");
    if (!no_room.empty()) return absl::ResourceExhaustedError(absl::StrCat(no_room, " (", detail, ")"));
  }
  switch (primary) {
    case SQLITE_READONLY:
      return absl::UnavailableError(absl::StrCat("the database ", FileOf(db), " is read-only (", detail,
                                                 "); make the file and its directory writable"));
    case SQLITE_IOERR:
    case SQLITE_CANTOPEN:
      return absl::UnavailableError(absl::StrCat("I/O error on ", FileOf(db), " (", detail,
                                                 sys ? absl::StrCat(", errno ", sys) : "", ")"));
    case SQLITE_BUSY:
    case SQLITE_LOCKED:
      return absl::UnavailableError(absl::StrCat(detail, "; retry"));
    case SQLITE_CORRUPT:
    case SQLITE_NOTADB:
      return absl::DataLossError(detail);
    case SQLITE_NOMEM:
      return absl::ResourceExhaustedError(detail);
    default:
      return absl::InternalError(detail);
  }
}

absl::Status LastError(sqlite3* db, const std::string& what) { return Error(db, sqlite3_extended_errcode(db), what); }

absl::Status Exec(sqlite3* db, const char* sql, const char* what) {
  char* err = nullptr;
  const int rc = sqlite3_exec(db, sql, nullptr, nullptr, &err);
  sqlite3_free(err);  // the same text as sqlite3_errmsg
  if (rc == SQLITE_OK) return absl::OkStatus();
  const int extended = sqlite3_extended_errcode(db);
  return Error(db, (extended & 0xff) == (rc & 0xff) ? extended : rc, what);
}

}  // namespace gaga::sqlite
