// storage/backup.h on real SQLite files: a backup taken while another
// connection keeps committing is one consistent snapshot and finishes without
// restarting; the copy holds the stage cache and the job records; bad paths
// give the documented codes and never leave a half-written file.
#include "storage/backup.h"

#include <sqlite3.h>
#include <unistd.h>

#include <atomic>
#include <filesystem>
#include <fstream>
#include <random>
#include <thread>

#include <gtest/gtest.h>

#include "storage/job_store.h"
#include "storage/stage_cache.h"

namespace gaga {
namespace {

namespace fs = std::filesystem;

class BackupTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("gaga_backup_test_" + std::to_string(::getpid()) + "_" +
                                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string Path(const std::string& name) const { return (dir_ / name).string(); }
  fs::path dir_;
};

sqlite3* OpenDb(const std::string& path) {
  sqlite3* db = nullptr;
  EXPECT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  sqlite3_busy_timeout(db, 5000);
  return db;
}

int64_t QueryInt(sqlite3* db, const char* sql) {
  sqlite3_stmt* st = nullptr;
  EXPECT_EQ(sqlite3_prepare_v2(db, sql, -1, &st, nullptr), SQLITE_OK) << sqlite3_errmsg(db);
  int64_t v = -1;
  if (sqlite3_step(st) == SQLITE_ROW) v = sqlite3_column_int64(st, 0);
  sqlite3_finalize(st);
  return v;
}

TEST_F(BackupTest, ABackupUnderConcurrentWritesIsOneConsistentSnapshotAndDoesNotRestart) {
  const std::string src = Path("live.db");
  sqlite3* db = OpenDb(src);
  ASSERT_EQ(sqlite3_exec(db,
                         "PRAGMA page_size=4096; PRAGMA journal_mode=WAL;"
                         "CREATE TABLE ledger(id INTEGER PRIMARY KEY, a INTEGER, b INTEGER, pad BLOB);",
                         nullptr, nullptr, nullptr),
            SQLITE_OK);
  // ~40 MB in rows whose a + b is always 0: a torn copy would break it.
  ASSERT_EQ(sqlite3_exec(db,
                         "WITH RECURSIVE n(i) AS (SELECT 1 UNION ALL SELECT i + 1 FROM n WHERE i < 10000) "
                         "INSERT INTO ledger(a, b, pad) SELECT i, -i, randomblob(4000) FROM n;",
                         nullptr, nullptr, nullptr),
            SQLITE_OK);
  // A writer moving value between rows, one transaction per move, throughout.
  std::atomic<bool> stop{false};
  std::atomic<int64_t> commits{0};
  std::thread writer([&] {
    sqlite3* w = OpenDb(src);
    std::mt19937 rng(7);
    while (!stop.load()) {
      const int row = 1 + static_cast<int>(rng() % 10000), other = 1 + static_cast<int>(rng() % 10000);
      const std::string sql = "BEGIN IMMEDIATE; UPDATE ledger SET a = a + 5 WHERE id = " + std::to_string(row) +
                              "; UPDATE ledger SET b = b - 5 WHERE id = " + std::to_string(other) + "; COMMIT;";
      if (sqlite3_exec(w, sql.c_str(), nullptr, nullptr, nullptr) == SQLITE_OK) commits.fetch_add(1);
    }
    sqlite3_close(w);
  });
  while (commits.load() < 20) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  const int64_t before = commits.load();
  BackupOptions options;
  options.pages_per_step = 64;  // many steps: each a chance for a writer to get in
  int64_t progress_calls = 0, last_total = 0;
  options.on_progress = [&](int64_t, int64_t total) {
    ++progress_calls;
    last_total = total;
    std::this_thread::sleep_for(std::chrono::microseconds(200));  // let the writer commit between steps
  };
  absl::StatusOr<BackupReport> r = BackupDatabase(src, Path("copy.db"), options);
  const int64_t during = commits.load() - before;
  stop = true;
  writer.join();
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_TRUE(r->snapshot);
  // Writers were never blocked: they committed while the copy ran.
  EXPECT_GT(during, 10) << "the writer made no progress during the backup";
  // No restart: the step count is what the page count needs.
  const int64_t needed = (last_total + options.pages_per_step - 1) / options.pages_per_step;
  EXPECT_LE(r->steps, needed + 1) << "the backup restarted";
  EXPECT_EQ(progress_calls, r->steps);
  EXPECT_GT(r->pages, 9000);
  EXPECT_EQ(r->bytes, static_cast<int64_t>(fs::file_size(Path("copy.db"))));
  EXPECT_FALSE(fs::exists(Path("copy.db.partial")));

  sqlite3* copy = OpenDb(Path("copy.db"));
  EXPECT_EQ(QueryInt(copy, "SELECT COUNT(*) FROM ledger"), 10000);
  EXPECT_EQ(QueryInt(copy, "SELECT SUM(a) + SUM(b) FROM ledger"), 0) << "the copy is not one snapshot";
  sqlite3_close(copy);
  sqlite3_close(db);
}

TEST_F(BackupTest, TheCopyHoldsTheStageCacheAndTheJobRecords) {
  const std::string src = Path("gaga.db");
  auto cache = *StageCache::Open(src);
  auto store = *JobStore::Open(src);
  const std::string explore_blob(3 << 20, 'e'), organize_blob = "organized";
  ASSERT_TRUE(cache->Put("explore", std::string(64, 'a'), "", explore_blob).ok());
  ASSERT_TRUE(cache->Put("organize", std::string(64, 'b'), std::string(64, 'a'), organize_blob).ok());
  JobRow row;
  row.id = "0123456789abcdef";
  row.state = 3;
  row.model = "dog";
  row.job = "serialized job";
  ASSERT_TRUE(store->Insert(&row).ok());
  ASSERT_TRUE(store->Finish(row.id, 4, "finished job", "the result", {{"trackway.svg", "<svg/>"}}).ok());
  // Backed up while both connections are open, as in a running server.
  absl::StatusOr<BackupReport> r = BackupDatabase(src, Path("backup.db"));
  ASSERT_TRUE(r.ok()) << r.status();

  auto restored_cache = *StageCache::Open(Path("backup.db"));
  auto restored_store = *JobStore::Open(Path("backup.db"));
  auto stats = *restored_cache->Stats();
  EXPECT_EQ(stats["explore"].entries, 1);
  EXPECT_EQ(stats["explore"].bytes, static_cast<int64_t>(explore_blob.size()));
  EXPECT_EQ(stats["organize"].entries, 1);
  EXPECT_EQ(**restored_cache->Get("explore", std::string(64, 'a')), explore_blob);
  EXPECT_EQ(**restored_cache->Get("organize", std::string(64, 'b')), organize_blob);
  auto job = *restored_store->Get(row.id);
  ASSERT_TRUE(job.has_value());
  EXPECT_EQ(job->state, 4);
  EXPECT_EQ(job->job, "finished job");
  EXPECT_EQ(**restored_store->Result(row.id), "the result");
  EXPECT_EQ(**restored_store->ExportData(row.id, "trackway.svg"), "<svg/>");
}

TEST_F(BackupTest, BadPathsGiveTheirCodesAndLeaveNoPartialFile) {
  EXPECT_EQ(BackupDatabase(Path("absent.db"), Path("x.db")).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(BackupDatabase("", Path("x.db")).status().code(), absl::StatusCode::kInvalidArgument);
  auto cache = *StageCache::Open(Path("gaga.db"));
  ASSERT_TRUE(cache->Put("explore", std::string(64, 'c'), "", "blob").ok());
  const absl::Status same = BackupDatabase(Path("gaga.db"), Path("gaga.db")).status();
  EXPECT_EQ(same.code(), absl::StatusCode::kInvalidArgument) << same;
  EXPECT_NE(same.message().find("--to"), std::string::npos) << same;
  const absl::Status nodir = BackupDatabase(Path("gaga.db"), Path("no/such/dir/x.db")).status();
  EXPECT_EQ(nodir.code(), absl::StatusCode::kUnavailable) << nodir;
  EXPECT_FALSE(fs::exists(Path("no")));
  // A failed backup leaves an older backup in place: the destination is a
  // directory here, so the rename fails after the copy was made.
  fs::create_directories(Path("taken.db/sub"));
  EXPECT_FALSE(BackupDatabase(Path("gaga.db"), Path("taken.db")).ok());
  EXPECT_TRUE(fs::is_directory(Path("taken.db/sub")));
  EXPECT_FALSE(fs::exists(Path("taken.db.partial")));
  // Overwriting an older backup file works and replaces it whole.
  std::ofstream(Path("old.db")) << "not a database";
  ASSERT_TRUE(BackupDatabase(Path("gaga.db"), Path("old.db")).ok());
  auto restored = *StageCache::Open(Path("old.db"));
  EXPECT_EQ(**restored->Get("explore", std::string(64, 'c')), "blob");
}

}  // namespace
}  // namespace gaga
