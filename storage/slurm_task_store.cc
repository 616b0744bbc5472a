#include "storage/slurm_task_store.h"

#include <sqlite3.h>

#include "absl/strings/str_cat.h"
#include "storage/clock.h"
#include "storage/sqlite_util.h"

namespace gaga {
namespace {

using sqlite::Stmt;

}  // namespace

absl::StatusOr<std::unique_ptr<SlurmTaskStore>> SlurmTaskStore::Open(const std::string& path) {
  absl::StatusOr<sqlite3*> db = sqlite::Open(path, "slurm_tasks", sqlite::kStoreBusyTimeoutMs);
  if (!db.ok()) return db.status();
  std::unique_ptr<SlurmTaskStore> store(new SlurmTaskStore(*db));
  if (absl::Status s = sqlite::Exec(*db,
                                    "PRAGMA page_size=16384; PRAGMA journal_mode=WAL; PRAGMA synchronous=NORMAL;"
                                    "CREATE TABLE IF NOT EXISTS slurm_tasks ("
                                    "  task_id TEXT PRIMARY KEY, owner TEXT NOT NULL, batch TEXT NOT NULL,"
                                    "  idx INTEGER NOT NULL, job_name TEXT NOT NULL, slurm_id TEXT NOT NULL,"
                                    "  attempts INTEGER NOT NULL, state INTEGER NOT NULL, reason TEXT NOT NULL,"
                                    "  updated_ms INTEGER NOT NULL);"
                                    "CREATE INDEX IF NOT EXISTS slurm_tasks_owner ON slurm_tasks(owner);",
                                    "slurm_tasks");
      !s.ok()) {
    return s;
  }
  return store;
}

SlurmTaskStore::~SlurmTaskStore() { sqlite3_close(db_); }

absl::Status SlurmTaskStore::PutLocked(const SlurmTaskRow& row) {
  Stmt st(db_,
          "INSERT INTO slurm_tasks(task_id, owner, batch, idx, job_name, slurm_id, attempts, state, reason,"
          " updated_ms) VALUES(?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10) ON CONFLICT(task_id) DO UPDATE SET"
          " owner = ?2, batch = ?3, idx = ?4, job_name = ?5, slurm_id = ?6, attempts = ?7, state = ?8, reason = ?9,"
          " updated_ms = ?10");
  st.Text(1, row.task_id);
  st.Text(2, row.owner);
  st.Text(3, row.batch);
  st.Int(4, row.index);
  st.Text(5, row.job_name);
  st.Text(6, row.slurm_id);
  st.Int(7, row.attempts);
  st.Int(8, row.state);
  st.Text(9, row.reason);
  st.Int(10, NowMs());
  if (st.Step() != SQLITE_DONE) return sqlite::LastError(db_, "slurm_tasks: put");
  return absl::OkStatus();
}

absl::Status SlurmTaskStore::Put(const SlurmTaskRow& row) {
  std::lock_guard lock(mu_);
  return PutLocked(row);
}

absl::Status SlurmTaskStore::PutAll(const std::vector<SlurmTaskRow>& rows) {
  std::lock_guard lock(mu_);
  if (absl::Status s = sqlite::Exec(db_, "BEGIN IMMEDIATE", "slurm_tasks"); !s.ok()) return s;
  for (const SlurmTaskRow& row : rows) {
    if (absl::Status s = PutLocked(row); !s.ok()) {
      (void)sqlite::Exec(db_, "ROLLBACK", "slurm_tasks");
      return s;
    }
  }
  return sqlite::Exec(db_, "COMMIT", "slurm_tasks");
}

absl::StatusOr<std::vector<SlurmTaskRow>> SlurmTaskStore::All() {
  std::lock_guard lock(mu_);
  Stmt st(db_,
          "SELECT task_id, owner, batch, idx, job_name, slurm_id, attempts, state, reason, updated_ms FROM slurm_tasks"
          " ORDER BY rowid");
  std::vector<SlurmTaskRow> out;
  int rc;
  while ((rc = st.Step()) == SQLITE_ROW) {
    SlurmTaskRow r;
    r.task_id = st.ColText(0);
    r.owner = st.ColText(1);
    r.batch = st.ColText(2);
    r.index = static_cast<int>(st.ColInt(3));
    r.job_name = st.ColText(4);
    r.slurm_id = st.ColText(5);
    r.attempts = static_cast<int>(st.ColInt(6));
    r.state = static_cast<int>(st.ColInt(7));
    r.reason = st.ColText(8);
    r.updated_ms = st.ColInt(9);
    out.push_back(std::move(r));
  }
  if (rc != SQLITE_DONE) return sqlite::LastError(db_, "slurm_tasks: list");
  return out;
}

absl::StatusOr<bool> SlurmTaskStore::Delete(const std::string& task_id) {
  std::lock_guard lock(mu_);
  Stmt st(db_, "DELETE FROM slurm_tasks WHERE task_id = ?1");
  st.Text(1, task_id);
  if (st.Step() != SQLITE_DONE) return sqlite::LastError(db_, "slurm_tasks: delete");
  return sqlite3_changes(db_) > 0;
}

}  // namespace gaga
