// The job store against a real SQLite file shared with another writer: a job
// record written while the stage cache (another connection to the same file)
// commits a large space waits for it instead of failing with "database is
// locked" (found by Study 5: a 1.9 GB explored space held the write lock for
// longer than the old 5 s timeout, and a finished child's outcome was lost).
#include "storage/job_store.h"

#include <sqlite3.h>

#include <chrono>
#include <string>
#include <thread>

#include <gtest/gtest.h>

#include "tests/storage/sqlite_file.h"
#include "tests/storage/temp_db.h"

namespace gaga {
namespace {

// Longer than the 5 s the stores used to wait.
constexpr auto kWriterHold = std::chrono::milliseconds(6000);

TEST(JobStore, AWriteWaitsForAnotherConnectionsLongTransaction) {
  const TempDbFile db("gaga_job_store_test");
  const std::string& path = db.path();
  auto store = JobStore::Open(path);
  ASSERT_TRUE(store.ok()) << store.status();
  JobRow row;
  row.id = "job-1";
  row.model = "dog";
  row.job = "v1";
  ASSERT_TRUE((*store)->Insert(&row).ok());

  // Another connection takes the write lock and holds it.
  sqlite3* other = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &other), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(other, "BEGIN IMMEDIATE; CREATE TABLE IF NOT EXISTS filler(x); INSERT INTO filler VALUES(1);",
                         nullptr, nullptr, nullptr),
            SQLITE_OK);
  const auto t0 = std::chrono::steady_clock::now();
  std::thread writer([&] {
    std::this_thread::sleep_for(kWriterHold);
    sqlite3_exec(other, "COMMIT", nullptr, nullptr, nullptr);
  });
  const absl::Status finished = (*store)->Finish("job-1", 3, "v2", "result", {{"a.csv", "1,2"}});
  const auto waited = std::chrono::steady_clock::now() - t0;
  writer.join();
  sqlite3_close(other);
  EXPECT_TRUE(finished.ok()) << finished;
  EXPECT_GE(waited, kWriterHold - std::chrono::milliseconds(100));  // it did wait for the lock
  auto back = (*store)->Get("job-1");
  ASSERT_TRUE(back.ok() && back->has_value());
  EXPECT_EQ((*back)->state, 3);
  EXPECT_EQ((*back)->job, "v2");
  EXPECT_EQ(**(*store)->Result("job-1"), "result");
  store->reset();
}

// A file made before the attempt count gains it (0 for its jobs); starts add
// one, a run handed back takes one off, never below 0; it survives reopening.
TEST(JobStore, AnOlderFileGainsTheAttemptCountThatStartsAndReturnsKeep) {
  const TempDbFile db("gaga_job_store_attempts");
  ASSERT_EQ(ExecSqlOnFile(db.path(),
                          "CREATE TABLE jobs (id TEXT PRIMARY KEY, seq INTEGER NOT NULL UNIQUE, request_id TEXT UNIQUE,"
                          " state INTEGER NOT NULL, model TEXT NOT NULL, priority INTEGER NOT NULL, job BLOB NOT NULL,"
                          " result BLOB);"
                          "INSERT INTO jobs VALUES('old', 1, NULL, 2, 'dog', 0, 'bytes', NULL);"),
            SQLITE_OK);
  {
    auto store = JobStore::Open(db.path());
    ASSERT_TRUE(store.ok()) << store.status();
    auto old = (*store)->Get("old");
    ASSERT_TRUE(old.ok() && old->has_value()) << old.status();
    EXPECT_EQ((*old)->attempts, 0);
    EXPECT_EQ((*old)->job, "bytes");
    ASSERT_TRUE((*store)->Update("old", 2, "b1", JobStore::Attempt::kStarted).ok());
    ASSERT_TRUE((*store)->Update("old", 2, "b2", JobStore::Attempt::kStarted).ok());
    ASSERT_TRUE((*store)->Update("old", 2, "b3").ok());
    EXPECT_EQ((**(*store)->Get("old")).attempts, 2);
    ASSERT_TRUE((*store)->Update("old", 1, "b4", JobStore::Attempt::kReturned).ok());
    EXPECT_EQ((**(*store)->Get("old")).attempts, 1);
    JobRow fresh;
    fresh.id = "new";
    fresh.model = "dog";
    fresh.job = "n";
    fresh.state = 1;
    ASSERT_TRUE((*store)->Insert(&fresh).ok());
    EXPECT_EQ((**(*store)->Get("new")).attempts, 0);
  }
  auto store = JobStore::Open(db.path());  // migrated once; reopening keeps the counts
  ASSERT_TRUE(store.ok()) << store.status();
  auto rows = (*store)->WithStates({1, 2});
  ASSERT_TRUE(rows.ok()) << rows.status();
  ASSERT_EQ(rows->size(), 2u);
  EXPECT_EQ((*rows)[0].attempts, 1);
  ASSERT_TRUE((*store)->Update("old", 1, "b5", JobStore::Attempt::kReturned).ok());
  ASSERT_TRUE((*store)->Update("old", 1, "b6", JobStore::Attempt::kReturned).ok());
  EXPECT_EQ((**(*store)->Get("old")).attempts, 0);
}

}  // namespace
}  // namespace gaga
