// The stores on a disk that takes no writes, with real faults on a real
// SQLite file (tests/storage/disk_faults.h): a file size limit (writes fail
// with EFBIG, as on a full disk), a page cap (SQLITE_FULL through SQLite's
// own path) and a read-only file (the immutable attribute as root). Each
// write fails with the canonical code naming the file and the fault, reads go
// on, and the job store remembers the fault until a write succeeds again.
#include <sqlite3.h>

#include <string>

#include <gtest/gtest.h>

#include "storage/job_store.h"
#include "storage/model_store.h"
#include "storage/sqlite_util.h"
#include "storage/stage_cache.h"
#include "tests/storage/disk_faults.h"
#include "tests/storage/temp_db.h"

namespace gaga {
namespace {

using testing::ReadOnlyFile;
using testing::ScopedFileSizeLimit;

bool Contains(const absl::Status& s, const std::string& text) {
  return std::string(s.message()).find(text) != std::string::npos;
}

JobRow Row(const std::string& id, const std::string& bytes = "job") {
  JobRow row;
  row.id = id;
  row.model = "dog";
  row.job = bytes;
  return row;
}

TEST(DiskFaults, AFullDiskIsResourceExhaustedNamingTheFileUntilAWriteSucceeds) {
  const TempDbFile db("gaga_disk_fault_full");
  auto store = JobStore::Open(db.path());
  ASSERT_TRUE(store.ok()) << store.status();
  JobRow first = Row("job-1");
  ASSERT_TRUE((*store)->Insert(&first).ok());
  EXPECT_TRUE((*store)->write_fault().ok());
  {
    ScopedFileSizeLimit full(1);
    JobRow second = Row("job-2", std::string(100000, 'x'));
    const absl::Status insert = (*store)->Insert(&second);
    EXPECT_EQ(insert.code(), absl::StatusCode::kResourceExhausted) << insert;
    EXPECT_TRUE(Contains(insert, "the database " + db.path() + " has reached the file size limit")) << insert;
    const absl::Status finish = (*store)->Finish("job-1", 3, std::string(100000, 'y'), "result", {{"a.csv", "1"}});
    EXPECT_EQ(finish.code(), absl::StatusCode::kResourceExhausted) << finish;
    EXPECT_EQ((*store)->write_fault().code(), absl::StatusCode::kResourceExhausted);
    EXPECT_EQ((*store)->Probe().code(), absl::StatusCode::kResourceExhausted);
    // Reads go on, and nothing of the failed writes is visible.
    auto back = (*store)->Get("job-1");
    ASSERT_TRUE(back.ok() && back->has_value()) << back.status();
    EXPECT_EQ((*back)->job, "job");
    EXPECT_FALSE(*(*store)->Get("job-2"));
    EXPECT_FALSE((*store)->write_fault().ok()) << "a read does not clear the fault";
  }
  // Room again: the probe's write clears the fault, and writes work.
  EXPECT_TRUE((*store)->Probe().ok());
  EXPECT_TRUE((*store)->write_fault().ok());
  ASSERT_TRUE((*store)->Finish("job-1", 3, "done", "result", {{"a.csv", "1"}}).ok());
  EXPECT_EQ(**(*store)->Result("job-1"), "result");
}

TEST(DiskFaults, AReadOnlyFileOpensReadOnlyAndRefusesWritesAsUnavailable) {
  const TempDbFile db("gaga_disk_fault_ro");
  {
    auto store = JobStore::Open(db.path());
    ASSERT_TRUE(store.ok()) << store.status();
    JobRow row = Row("job-1");
    ASSERT_TRUE((*store)->Insert(&row).ok());
    ASSERT_TRUE(ModelStore::Open(db.path()).ok());
  }
  ReadOnlyFile read_only(db.path());
  if (!read_only.ok()) GTEST_SKIP() << "cannot make a file read-only here (uid " << geteuid() << ")";
  auto store = JobStore::Open(db.path());
  ASSERT_TRUE(store.ok()) << store.status();
  EXPECT_TRUE((*store)->read_only()) << read_only.how();
  EXPECT_EQ((*store)->write_fault().code(), absl::StatusCode::kUnavailable);
  EXPECT_TRUE(Contains((*store)->write_fault(), "read-only")) << (*store)->write_fault();
  auto back = (*store)->Get("job-1");
  ASSERT_TRUE(back.ok() && back->has_value()) << back.status();
  JobRow row = Row("job-2");
  const absl::Status insert = (*store)->Insert(&row);
  EXPECT_EQ(insert.code(), absl::StatusCode::kUnavailable) << insert;
  EXPECT_TRUE(Contains(insert, "read-only")) << insert;
  const absl::Status update = (*store)->Update("job-1", 2, "x");
  EXPECT_EQ(update.code(), absl::StatusCode::kUnavailable) << update;
  // An upload too.
  auto models = ModelStore::Open(db.path());
  ASSERT_TRUE(models.ok()) << models.status();
  const absl::Status upload = (*models)->Insert({Sha256Hex("m"), "m", "textproto", "m", 1});
  EXPECT_EQ(upload.code(), absl::StatusCode::kUnavailable) << upload;
  EXPECT_TRUE(Contains(upload, "read-only")) << upload;
}

TEST(DiskFaults, AnUploadOnAFullDiskIsResourceExhaustedAndNotStored) {
  const TempDbFile db("gaga_disk_fault_model");
  auto models = ModelStore::Open(db.path());
  ASSERT_TRUE(models.ok()) << models.status();
  const std::string content(200000, 'm');
  {
    ScopedFileSizeLimit full(1);
    const absl::Status upload = (*models)->Insert({Sha256Hex(content), "big", "textproto", content, 1});
    EXPECT_EQ(upload.code(), absl::StatusCode::kResourceExhausted) << upload;
    EXPECT_TRUE(Contains(upload, "file size limit")) << upload;
  }
  EXPECT_FALSE(*(*models)->FindByName("big"));
  EXPECT_TRUE((*models)->Insert({Sha256Hex(content), "big", "textproto", content, 1}).ok());
}

TEST(DiskFaults, TheStageCacheServesWhatItHoldsWhenTheDiskTakesNoWrites) {
  const TempDbFile db("gaga_disk_fault_cache");
  auto cache = StageCache::Open(db.path());
  ASSERT_TRUE(cache.ok()) << cache.status();
  const std::string blob(300000, 'b');
  ASSERT_TRUE((*cache)->Put("explore", "k1", "", blob).ok());
  ScopedFileSizeLimit full(1);
  // A hit still counts and touches the entry (writes), best effort.
  auto hit = (*cache)->Get("explore", "k1");
  ASSERT_TRUE(hit.ok()) << hit.status();
  ASSERT_TRUE(hit->has_value());
  EXPECT_EQ(**hit, blob);
  const absl::Status put = (*cache)->Put("explore", "k2", "", blob);
  EXPECT_EQ(put.code(), absl::StatusCode::kResourceExhausted) << put;
  full.Lift();
  auto miss = (*cache)->Get("explore", "k2");
  ASSERT_TRUE(miss.ok()) << miss.status();
  EXPECT_FALSE(miss->has_value()) << "the refused put left nothing";
}

TEST(DiskFaults, SqliteResultsMapOntoCanonicalCodes) {
  const TempDbFile db("gaga_disk_fault_codes");
  absl::StatusOr<sqlite3*> rw = sqlite::Open(db.path(), "t", 1000);
  ASSERT_TRUE(rw.ok()) << rw.status();
  ASSERT_TRUE(sqlite::Exec(*rw, "CREATE TABLE t(x BLOB)", "t").ok());
  // SQLITE_FULL from the page cap: the database cannot grow.
  ASSERT_TRUE(sqlite::Exec(*rw, "PRAGMA max_page_count = 3", "t").ok());
  const absl::Status full = sqlite::Exec(*rw, "INSERT INTO t VALUES(zeroblob(100000))", "t: insert");
  EXPECT_EQ(full.code(), absl::StatusCode::kResourceExhausted) << full;
  EXPECT_TRUE(Contains(full, "the disk holding " + db.path() + " is full")) << full;
  EXPECT_TRUE(Contains(full, "t: insert")) << full;
  // SQLITE_READONLY from a read-only connection.
  absl::StatusOr<sqlite3*> ro = sqlite::Open(db.path(), "t", 1000, /*read_only=*/true);
  ASSERT_TRUE(ro.ok()) << ro.status();
  EXPECT_TRUE(sqlite::ReadOnly(*ro));
  EXPECT_FALSE(sqlite::ReadOnly(*rw));
  const absl::Status read_only = sqlite::Exec(*ro, "INSERT INTO t VALUES(1)", "t: insert");
  EXPECT_EQ(read_only.code(), absl::StatusCode::kUnavailable) << read_only;
  EXPECT_TRUE(Contains(read_only, "is read-only")) << read_only;
  // Other errors stay INTERNAL; a missing file cannot be opened read-only.
  EXPECT_EQ(sqlite::Exec(*rw, "SELECT * FROM no_such_table", "t").code(), absl::StatusCode::kInternal);
  EXPECT_EQ(sqlite::Open(db.path() + ".absent", "t", 1000, true).status().code(), absl::StatusCode::kUnavailable);
  sqlite3_close(*ro);
  sqlite3_close(*rw);
}

}  // namespace
}  // namespace gaga
