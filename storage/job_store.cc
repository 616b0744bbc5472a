#include "storage/job_store.h"

#include <sqlite3.h>

#include <algorithm>

#include "storage/sqlite_util.h"

#include "absl/strings/str_cat.h"

namespace gaga {
namespace {

using sqlite::Stmt;

constexpr char kRowColumns[] = "id, seq, COALESCE(request_id, ''), state, model, priority, job";

JobRow ReadRow(Stmt& st) {
  JobRow r;
  r.id = st.ColText(0);
  r.seq = st.ColInt(1);
  r.request_id = st.ColText(2);
  r.state = static_cast<int>(st.ColInt(3));
  r.model = st.ColText(4);
  r.priority = static_cast<int>(st.ColInt(5));
  r.job = st.ColBlob(6);
  return r;
}

}  // namespace

absl::StatusOr<std::unique_ptr<JobStore>> JobStore::Open(const std::string& path) {
  absl::StatusOr<sqlite3*> db = sqlite::Open(path, "jobs", sqlite::kStoreBusyTimeoutMs);
  if (!db.ok()) return db.status();
  std::unique_ptr<JobStore> store(new JobStore(*db));
  if (absl::Status s = store->Exec(
          "PRAGMA page_size=16384; PRAGMA journal_mode=WAL; PRAGMA synchronous=NORMAL; PRAGMA foreign_keys=ON;"
          "CREATE TABLE IF NOT EXISTS jobs ("
          "  id TEXT PRIMARY KEY, seq INTEGER NOT NULL UNIQUE, request_id TEXT UNIQUE, state INTEGER NOT NULL,"
          "  model TEXT NOT NULL, priority INTEGER NOT NULL, job BLOB NOT NULL, result BLOB);"
          "CREATE INDEX IF NOT EXISTS jobs_state ON jobs(state, seq);"
          "CREATE TABLE IF NOT EXISTS job_exports ("
          "  job_id TEXT NOT NULL REFERENCES jobs(id) ON DELETE CASCADE, name TEXT NOT NULL, data BLOB NOT NULL,"
          "  PRIMARY KEY(job_id, name));");
      !s.ok()) {
    return s;
  }
  return store;
}

JobStore::~JobStore() { sqlite3_close(db_); }

absl::Status JobStore::Exec(const char* sql) { return sqlite::Exec(db_, sql, "jobs"); }

absl::Status JobStore::Insert(JobRow* row) {
  std::lock_guard lock(mu_);
  if (absl::Status s = Exec("BEGIN IMMEDIATE"); !s.ok()) return s;
  Stmt st(db_, "INSERT INTO jobs(id, seq, request_id, state, model, priority, job) VALUES(?1, "
               "(SELECT COALESCE(MAX(seq), 0) + 1 FROM jobs), NULLIF(?2, ''), ?3, ?4, ?5, ?6) RETURNING seq");
  st.Text(1, row->id);
  st.Text(2, row->request_id);
  st.Int(3, row->state);
  st.Text(4, row->model);
  st.Int(5, row->priority);
  st.Blob(6, row->job);
  const int rc = st.Step();
  if (rc != SQLITE_ROW) {
    const bool dup = sqlite3_extended_errcode(db_) == SQLITE_CONSTRAINT_UNIQUE;
    const std::string msg = sqlite3_errmsg(db_);
    (void)Exec("ROLLBACK");
    if (dup) return absl::AlreadyExistsError("jobs: request_id already used");
    return absl::InternalError(absl::StrCat("jobs: insert: ", msg));
  }
  row->seq = st.ColInt(0);
  while (st.Step() == SQLITE_ROW) {
  }
  return Exec("COMMIT");
}

absl::Status JobStore::Update(const std::string& id, int state, const std::string& job) {
  std::lock_guard lock(mu_);
  Stmt st(db_, "UPDATE jobs SET state = ?2, job = ?3 WHERE id = ?1");
  st.Text(1, id);
  st.Int(2, state);
  st.Blob(3, job);
  if (st.Step() != SQLITE_DONE) return absl::InternalError(absl::StrCat("jobs: update: ", sqlite3_errmsg(db_)));
  return absl::OkStatus();
}

absl::Status JobStore::Finish(const std::string& id, int state, const std::string& job, const std::string& result,
                              const std::vector<std::pair<std::string, std::string>>& exports) {
  std::lock_guard lock(mu_);
  if (absl::Status s = Exec("BEGIN IMMEDIATE"); !s.ok()) return s;
  Stmt st(db_, "UPDATE jobs SET state = ?2, job = ?3, result = ?4 WHERE id = ?1");
  st.Text(1, id);
  st.Int(2, state);
  st.Blob(3, job);
  st.Blob(4, result);
  bool ok = st.Step() == SQLITE_DONE;
  for (const auto& [name, data] : exports) {
    if (!ok) break;
    Stmt ex(db_, "INSERT OR REPLACE INTO job_exports(job_id, name, data) VALUES(?1, ?2, ?3)");
    ex.Text(1, id);
    ex.Text(2, name);
    ex.Blob(3, data);
    ok = ex.Step() == SQLITE_DONE;
  }
  if (!ok) {
    const std::string msg = sqlite3_errmsg(db_);
    (void)Exec("ROLLBACK");
    return absl::InternalError(absl::StrCat("jobs: finish: ", msg));
  }
  return Exec("COMMIT");
}

absl::StatusOr<std::optional<JobRow>> JobStore::Get(const std::string& id) {
  std::lock_guard lock(mu_);
  Stmt st(db_, absl::StrCat("SELECT ", kRowColumns, " FROM jobs WHERE id = ?1").c_str());
  st.Text(1, id);
  if (st.Step() == SQLITE_ROW) return std::optional<JobRow>(ReadRow(st));
  return std::optional<JobRow>();
}

absl::StatusOr<std::optional<JobRow>> JobStore::FindByRequestId(const std::string& request_id) {
  std::lock_guard lock(mu_);
  Stmt st(db_, absl::StrCat("SELECT ", kRowColumns, " FROM jobs WHERE request_id = ?1").c_str());
  st.Text(1, request_id);
  if (st.Step() == SQLITE_ROW) return std::optional<JobRow>(ReadRow(st));
  return std::optional<JobRow>();
}

absl::StatusOr<std::vector<JobRow>> JobStore::List(int64_t before_seq, int limit, int state, const std::string& model) {
  std::lock_guard lock(mu_);
  Stmt st(db_, absl::StrCat("SELECT ", kRowColumns,
                            " FROM jobs WHERE (?1 = 0 OR seq < ?1) AND (?2 = 0 OR state = ?2) AND (?3 = '' OR model = ?3)"
                            " ORDER BY seq DESC LIMIT ?4")
                   .c_str());
  st.Int(1, before_seq);
  st.Int(2, state);
  st.Text(3, model);
  st.Int(4, limit);
  std::vector<JobRow> out;
  while (st.Step() == SQLITE_ROW) out.push_back(ReadRow(st));
  return out;
}

absl::StatusOr<std::vector<JobRow>> JobStore::WithStates(const std::vector<int>& states) {
  std::vector<JobRow> out;
  for (int s : states) {
    std::lock_guard lock(mu_);
    Stmt st(db_, absl::StrCat("SELECT ", kRowColumns, " FROM jobs WHERE state = ?1 ORDER BY seq").c_str());
    st.Int(1, s);
    while (st.Step() == SQLITE_ROW) out.push_back(ReadRow(st));
  }
  std::sort(out.begin(), out.end(), [](const JobRow& a, const JobRow& b) { return a.seq < b.seq; });
  return out;
}

absl::StatusOr<std::optional<std::string>> JobStore::Result(const std::string& id) {
  std::lock_guard lock(mu_);
  Stmt st(db_, "SELECT result FROM jobs WHERE id = ?1 AND result IS NOT NULL");
  st.Text(1, id);
  if (st.Step() == SQLITE_ROW) return std::optional<std::string>(st.ColBlob(0));
  return std::optional<std::string>();
}

absl::StatusOr<std::optional<std::string>> JobStore::ExportData(const std::string& id, const std::string& name) {
  std::lock_guard lock(mu_);
  Stmt st(db_, "SELECT data FROM job_exports WHERE job_id = ?1 AND name = ?2");
  st.Text(1, id);
  st.Text(2, name);
  if (st.Step() == SQLITE_ROW) return std::optional<std::string>(st.ColBlob(0));
  return std::optional<std::string>();
}

absl::StatusOr<bool> JobStore::Delete(const std::string& id) {
  std::lock_guard lock(mu_);
  Stmt st(db_, "DELETE FROM jobs WHERE id = ?1");
  st.Text(1, id);
  if (st.Step() != SQLITE_DONE) return absl::InternalError(absl::StrCat("jobs: delete: ", sqlite3_errmsg(db_)));
  return sqlite3_changes(db_) > 0;
}

}  // namespace gaga
