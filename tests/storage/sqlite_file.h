// Test helper: raw SQL on a SQLite file in a connection of its own, e.g. to
// lay out a file as an older version of a store wrote it. Close the stores'
// connections first or expect SQLITE_BUSY. Header-only; thread-safe.
#ifndef GAGA_TESTS_STORAGE_SQLITE_FILE_H_
#define GAGA_TESTS_STORAGE_SQLITE_FILE_H_

#include <sqlite3.h>

#include <string>

namespace gaga {

// Runs `sql` (one or more statements) on the file at `path`, creating it if
// it is missing; SQLITE_OK, or the code of the open or of the first failure.
inline int ExecSqlOnFile(const std::string& path, const char* sql) {
  sqlite3* db = nullptr;
  int rc = sqlite3_open(path.c_str(), &db);
  if (rc == SQLITE_OK) rc = sqlite3_exec(db, sql, nullptr, nullptr, nullptr);
  sqlite3_close(db);
  return rc;
}

}  // namespace gaga

#endif  // GAGA_TESTS_STORAGE_SQLITE_FILE_H_
