#include "storage/job_store.h"

#include <sqlite3.h>

#include <algorithm>

#include "absl/strings/str_cat.h"
#include "storage/sqlite_util.h"

namespace gaga {
namespace {

using sqlite::Stmt;

JobRow ReadRow(Stmt& st) {
  JobRow r;
  r.id = st.ColText(0);
  r.seq = st.ColInt(1);
  r.request_id = st.ColText(2);
  r.state = static_cast<int>(st.ColInt(3));
  r.model = st.ColText(4);
  r.priority = static_cast<int>(st.ColInt(5));
  r.job = st.ColBlob(6);
  r.attempts = static_cast<int>(st.ColInt(7));
  return r;
}

}  // namespace

absl::StatusOr<std::unique_ptr<JobStore>> JobStore::Open(const std::string& path, bool read_only,
                                                         const absl::Status& cause) {
  absl::StatusOr<sqlite3*> db = sqlite::Open(path, "jobs", sqlite::kStoreBusyTimeoutMs, read_only);
  if (!db.ok()) return db.status();
  std::unique_ptr<JobStore> store(new JobStore(*db, read_only || sqlite::ReadOnly(*db)));
  if (store->read_only_) {
    store->fault_ =
        cause.ok() ? absl::UnavailableError(absl::StrCat("the database ", path,
                                                         " is read-only (the file cannot be written); make it "
                                                         "writable and restart the server"))
                   : absl::Status(cause.code(), absl::StrCat("the database is open read-only: ", cause.message(),
                                                             "; restart the server once it can be written"));
  }
  if (absl::Status s = store->Migrate(); !s.ok()) return s;
  return store;
}

absl::Status JobStore::Migrate() {
  if (!read_only_) {
    if (absl::Status s = Exec(
            "PRAGMA page_size=16384; PRAGMA journal_mode=WAL; PRAGMA synchronous=NORMAL; PRAGMA foreign_keys=ON;"
            "CREATE TABLE IF NOT EXISTS jobs ("
            "  id TEXT PRIMARY KEY, seq INTEGER NOT NULL UNIQUE, request_id TEXT UNIQUE, state INTEGER NOT NULL,"
            "  model TEXT NOT NULL, priority INTEGER NOT NULL, job BLOB NOT NULL, result BLOB,"
            "  attempts INTEGER NOT NULL DEFAULT 0);"
            "CREATE INDEX IF NOT EXISTS jobs_state ON jobs(state, seq);"
            "CREATE TABLE IF NOT EXISTS job_exports ("
            "  job_id TEXT NOT NULL REFERENCES jobs(id) ON DELETE CASCADE, name TEXT NOT NULL, data BLOB NOT NULL,"
            "  PRIMARY KEY(job_id, name));"
            "CREATE TABLE IF NOT EXISTS write_probe (id INTEGER PRIMARY KEY, data BLOB NOT NULL);");
        !s.ok()) {
      return s;
    }
  }
  // Files made before the attempt count: add it (0 for every job).
  has_attempts_ = false;
  {
    Stmt st(db_, "SELECT 1 FROM pragma_table_info('jobs') WHERE name = 'attempts'");
    has_attempts_ = st.ok() && st.Step() == SQLITE_ROW;
  }
  if (!has_attempts_ && !read_only_) {
    if (absl::Status s = Exec("ALTER TABLE jobs ADD COLUMN attempts INTEGER NOT NULL DEFAULT 0"); !s.ok()) return s;
    has_attempts_ = true;
  }
  return absl::OkStatus();
}

JobStore::~JobStore() { sqlite3_close(db_); }

std::string JobStore::RowColumns() const {
  return absl::StrCat("id, seq, COALESCE(request_id, ''), state, model, priority, job, ",
                      has_attempts_ ? "attempts" : "0");
}

absl::Status JobStore::Exec(const char* sql) { return sqlite::Exec(db_, sql, "jobs"); }

absl::Status JobStore::Track(absl::Status s) {
  std::lock_guard lock(fault_mu_);
  if (s.ok() && !read_only_) fault_ = absl::OkStatus();
  return s;
}

absl::Status JobStore::WriteError(int rc, const char* what, bool in_transaction) {
  const int extended = sqlite3_extended_errcode(db_);
  const int code = (extended & 0xff) == (rc & 0xff) ? extended : rc;
  absl::Status s = sqlite::Error(db_, code, absl::StrCat("jobs: ", what));
  const bool fault = sqlite::IsDiskFault(db_, code);
  if (in_transaction && !sqlite3_get_autocommit(db_)) (void)sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
  if (fault) {
    std::lock_guard lock(fault_mu_);
    fault_ = s;
  }
  return s;
}

absl::Status JobStore::write_fault() const {
  std::lock_guard lock(fault_mu_);
  return fault_;
}

absl::Status JobStore::Insert(JobRow* row) {
  std::lock_guard lock(mu_);
  if (int rc = sqlite3_exec(db_, "BEGIN IMMEDIATE", nullptr, nullptr, nullptr); rc != SQLITE_OK) {
    return WriteError(rc, "insert", true);
  }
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
    if (sqlite3_extended_errcode(db_) == SQLITE_CONSTRAINT_UNIQUE) {
      (void)Exec("ROLLBACK");
      return absl::AlreadyExistsError("jobs: request_id already used");
    }
    return WriteError(rc, "insert", true);
  }
  row->seq = st.ColInt(0);
  while (st.Step() == SQLITE_ROW) {
  }
  if (int c = sqlite3_exec(db_, "COMMIT", nullptr, nullptr, nullptr); c != SQLITE_OK) {
    return WriteError(c, "insert: commit", true);
  }
  return Track(absl::OkStatus());
}

absl::Status JobStore::Update(const std::string& id, int state, const std::string& job, Attempt attempt) {
  std::lock_guard lock(mu_);
  const char* sql = attempt == Attempt::kStarted    ? "UPDATE jobs SET state = ?2, job = ?3, attempts = attempts + 1 "
                                                      "WHERE id = ?1"
                    : attempt == Attempt::kReturned ? "UPDATE jobs SET state = ?2, job = ?3, "
                                                      "attempts = MAX(0, attempts - 1) WHERE id = ?1"
                                                    : "UPDATE jobs SET state = ?2, job = ?3 WHERE id = ?1";
  Stmt st(db_, sql);
  st.Text(1, id);
  st.Int(2, state);
  st.Blob(3, job);
  if (const int rc = st.Step(); rc != SQLITE_DONE) return WriteError(rc, "update", false);
  return Track(absl::OkStatus());
}

absl::Status JobStore::Finish(const std::string& id, int state, const std::string& job, const std::string& result,
                              const std::vector<std::pair<std::string, std::string>>& exports) {
  std::lock_guard lock(mu_);
  if (int rc = sqlite3_exec(db_, "BEGIN IMMEDIATE", nullptr, nullptr, nullptr); rc != SQLITE_OK) {
    return WriteError(rc, "finish", true);
  }
  Stmt st(db_, "UPDATE jobs SET state = ?2, job = ?3, result = ?4 WHERE id = ?1");
  st.Text(1, id);
  st.Int(2, state);
  st.Blob(3, job);
  st.Blob(4, result);
  int rc = st.Step();
  for (const auto& [name, data] : exports) {
    if (rc != SQLITE_DONE) break;
    Stmt ex(db_, "INSERT OR REPLACE INTO job_exports(job_id, name, data) VALUES(?1, ?2, ?3)");
    ex.Text(1, id);
    ex.Text(2, name);
    ex.Blob(3, data);
    rc = ex.Step();
  }
  if (rc != SQLITE_DONE) return WriteError(rc, "finish", true);
  if (int c = sqlite3_exec(db_, "COMMIT", nullptr, nullptr, nullptr); c != SQLITE_OK) {
    return WriteError(c, "finish: commit", true);
  }
  return Track(absl::OkStatus());
}

absl::Status JobStore::Probe(int64_t bytes) {
  std::lock_guard lock(mu_);
  if (read_only_) return write_fault();
  if (int rc = sqlite3_exec(db_, "BEGIN IMMEDIATE", nullptr, nullptr, nullptr); rc != SQLITE_OK) {
    return WriteError(rc, "write probe", true);
  }
  {
    Stmt st(db_, "INSERT OR REPLACE INTO write_probe(id, data) VALUES(1, zeroblob(?1))");
    st.Int(1, bytes);
    if (const int rc = st.Step(); rc != SQLITE_DONE) return WriteError(rc, "write probe", true);
  }
  if (int c = sqlite3_exec(db_, "COMMIT", nullptr, nullptr, nullptr); c != SQLITE_OK) {
    return WriteError(c, "write probe: commit", true);
  }
  Stmt del(db_, "DELETE FROM write_probe");
  if (const int rc = del.Step(); rc != SQLITE_DONE) return WriteError(rc, "write probe: delete", false);
  return Track(absl::OkStatus());
}

absl::StatusOr<std::optional<JobRow>> JobStore::GetWhere(const char* column, const std::string& value) {
  std::lock_guard lock(mu_);
  Stmt st(db_, absl::StrCat("SELECT ", RowColumns(), " FROM jobs WHERE ", column, " = ?1").c_str());
  st.Text(1, value);
  const int rc = st.Step();
  if (rc == SQLITE_ROW) return std::optional<JobRow>(ReadRow(st));
  if (rc != SQLITE_DONE) return sqlite::LastError(db_, "jobs: get");
  return std::optional<JobRow>();
}

absl::StatusOr<std::optional<JobRow>> JobStore::Get(const std::string& id) { return GetWhere("id", id); }

absl::StatusOr<std::optional<JobRow>> JobStore::FindByRequestId(const std::string& request_id) {
  return GetWhere("request_id", request_id);
}

absl::StatusOr<std::vector<JobRow>> JobStore::List(int64_t before_seq, int limit, int state, const std::string& model) {
  std::lock_guard lock(mu_);
  Stmt st(db_, absl::StrCat("SELECT ", RowColumns(),
                            " FROM jobs WHERE (?1 = 0 OR seq < ?1) AND (?2 = 0 OR state = ?2) AND (?3 = '' OR model = ?3)"
                            " ORDER BY seq DESC LIMIT ?4")
                   .c_str());
  st.Int(1, before_seq);
  st.Int(2, state);
  st.Text(3, model);
  st.Int(4, limit);
  std::vector<JobRow> out;
  int rc = SQLITE_ROW;
  while ((rc = st.Step()) == SQLITE_ROW) out.push_back(ReadRow(st));
  if (rc != SQLITE_DONE) return sqlite::LastError(db_, "jobs: list");
  return out;
}

absl::StatusOr<std::vector<JobRow>> JobStore::WithStates(const std::vector<int>& states) {
  std::vector<JobRow> out;
  for (int s : states) {
    std::lock_guard lock(mu_);
    Stmt st(db_, absl::StrCat("SELECT ", RowColumns(), " FROM jobs WHERE state = ?1 ORDER BY seq").c_str());
    st.Int(1, s);
    int rc = SQLITE_ROW;
    while ((rc = st.Step()) == SQLITE_ROW) out.push_back(ReadRow(st));
    if (rc != SQLITE_DONE) return sqlite::LastError(db_, "jobs: list by state");
  }
  std::sort(out.begin(), out.end(), [](const JobRow& a, const JobRow& b) { return a.seq < b.seq; });
  return out;
}

absl::StatusOr<std::optional<std::string>> JobStore::Result(const std::string& id) {
  std::lock_guard lock(mu_);
  Stmt st(db_, "SELECT result FROM jobs WHERE id = ?1 AND result IS NOT NULL");
  st.Text(1, id);
  const int rc = st.Step();
  if (rc == SQLITE_ROW) return std::optional<std::string>(st.ColBlob(0));
  if (rc != SQLITE_DONE) return sqlite::LastError(db_, "jobs: result");
  return std::optional<std::string>();
}

absl::StatusOr<std::optional<std::string>> JobStore::ExportData(const std::string& id, const std::string& name) {
  std::lock_guard lock(mu_);
  Stmt st(db_, "SELECT data FROM job_exports WHERE job_id = ?1 AND name = ?2");
  st.Text(1, id);
  st.Text(2, name);
  const int rc = st.Step();
  if (rc == SQLITE_ROW) return std::optional<std::string>(st.ColBlob(0));
  if (rc != SQLITE_DONE) return sqlite::LastError(db_, "jobs: export");
  return std::optional<std::string>();
}

absl::StatusOr<bool> JobStore::Delete(const std::string& id) {
  std::lock_guard lock(mu_);
  Stmt st(db_, "DELETE FROM jobs WHERE id = ?1");
  st.Text(1, id);
  if (const int rc = st.Step(); rc != SQLITE_DONE) return WriteError(rc, "delete", false);
  (void)Track(absl::OkStatus());
  return sqlite3_changes(db_) > 0;
}

}  // namespace gaga
