#include "storage/model_store.h"

#include <sqlite3.h>

#include "absl/strings/str_cat.h"
#include "storage/sqlite_util.h"

namespace gaga {
namespace {

using sqlite::Stmt;

constexpr char kColumns[] = "sha256, name, format, content, upload_time_ms";

StoredModel ReadModel(Stmt& st) {
  StoredModel m;
  m.sha256 = st.ColText(0);
  m.name = st.ColText(1);
  m.format = st.ColText(2);
  m.content = st.ColBlob(3);
  m.upload_time_ms = st.ColInt(4);
  return m;
}

absl::Status SqlError(sqlite3* db, const char* what) { return sqlite::LastError(db, absl::StrCat("models: ", what)); }

}  // namespace

absl::StatusOr<std::unique_ptr<ModelStore>> ModelStore::Open(const std::string& path, bool read_only) {
  absl::StatusOr<sqlite3*> db = sqlite::Open(path, "models", sqlite::kStoreBusyTimeoutMs, read_only);
  if (!db.ok()) return db.status();
  std::unique_ptr<ModelStore> store(new ModelStore(*db));
  if (read_only || sqlite::ReadOnly(*db)) return store;  // nothing to create; writes fail UNAVAILABLE
  if (absl::Status s = sqlite::Exec(
          *db,
          "PRAGMA page_size=16384; PRAGMA journal_mode=WAL; PRAGMA synchronous=NORMAL;"
          "CREATE TABLE IF NOT EXISTS models ("
          "  sha256 TEXT PRIMARY KEY, name TEXT NOT NULL UNIQUE, format TEXT NOT NULL,"
          "  content BLOB NOT NULL, upload_time_ms INTEGER NOT NULL);",
          "models");
      !s.ok()) {
    return s;
  }
  return store;
}

ModelStore::~ModelStore() { sqlite3_close(db_); }

absl::StatusOr<std::optional<StoredModel>> ModelStore::FindLocked(const char* column, const std::string& value) {
  Stmt st(db_, absl::StrCat("SELECT ", kColumns, " FROM models WHERE ", column, " = ?1").c_str());
  if (!st.ok()) return SqlError(db_, "find");
  st.Text(1, value);
  if (st.Step() == SQLITE_ROW) return std::optional<StoredModel>(ReadModel(st));
  return std::optional<StoredModel>();
}

absl::Status ModelStore::Insert(const StoredModel& m) {
  std::lock_guard lock(mu_);
  if (absl::Status s = sqlite::Exec(db_, "BEGIN IMMEDIATE", "models"); !s.ok()) return s;
  // Name the conflicting entry rather than report a bare constraint failure.
  for (const auto& [column, value] : {std::pair{"name", m.name}, std::pair{"sha256", m.sha256}}) {
    absl::StatusOr<std::optional<StoredModel>> found = FindLocked(column, value);
    if (!found.ok() || *found) {
      (void)sqlite::Exec(db_, "ROLLBACK", "models");
      if (!found.ok()) return found.status();
      return absl::AlreadyExistsError(
          std::string(column) == "name"
              ? absl::StrCat("name: a model named '", m.name, "' is already uploaded (sha256 ", (*found)->sha256,
                             "); delete it first")
              : absl::StrCat("content: the same file is already uploaded as '", (*found)->name, "'"));
    }
  }
  Stmt st(db_, "INSERT INTO models(sha256, name, format, content, upload_time_ms) VALUES(?1, ?2, ?3, ?4, ?5)");
  st.Text(1, m.sha256);
  st.Text(2, m.name);
  st.Text(3, m.format);
  st.Blob(4, m.content);
  st.Int(5, m.upload_time_ms);
  if (!st.ok() || st.Step() != SQLITE_DONE) {
    const absl::Status err = SqlError(db_, "insert");
    (void)sqlite::Exec(db_, "ROLLBACK", "models");
    return err;
  }
  if (absl::Status s = sqlite::Exec(db_, "COMMIT", "models: insert: commit"); !s.ok()) {
    if (!sqlite3_get_autocommit(db_)) (void)sqlite::Exec(db_, "ROLLBACK", "models");
    return s;
  }
  return absl::OkStatus();
}

absl::StatusOr<std::optional<StoredModel>> ModelStore::FindByName(const std::string& name) {
  std::lock_guard lock(mu_);
  return FindLocked("name", name);
}

absl::StatusOr<std::optional<StoredModel>> ModelStore::FindBySha256(const std::string& sha256) {
  std::lock_guard lock(mu_);
  return FindLocked("sha256", sha256);
}

absl::StatusOr<std::vector<StoredModel>> ModelStore::List() {
  std::lock_guard lock(mu_);
  Stmt st(db_, absl::StrCat("SELECT ", kColumns, " FROM models ORDER BY name").c_str());
  if (!st.ok()) return SqlError(db_, "list");
  std::vector<StoredModel> out;
  while (st.Step() == SQLITE_ROW) out.push_back(ReadModel(st));
  return out;
}

absl::StatusOr<bool> ModelStore::Delete(const std::string& sha256) {
  std::lock_guard lock(mu_);
  Stmt st(db_, "DELETE FROM models WHERE sha256 = ?1");
  st.Text(1, sha256);
  if (!st.ok() || st.Step() != SQLITE_DONE) return SqlError(db_, "delete");
  return sqlite3_changes(db_) > 0;
}

}  // namespace gaga
