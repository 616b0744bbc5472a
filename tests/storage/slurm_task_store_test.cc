// storage/SlurmTaskStore on a real SQLite file: rows survive reopening,
// update in place by task id (keeping their order), and delete.
#include "storage/slurm_task_store.h"

#include <unistd.h>

#include <filesystem>

#include <gtest/gtest.h>

namespace gaga {
namespace {

namespace fs = std::filesystem;

TEST(SlurmTaskStoreTest, RowsSurviveReopeningAndReplaceByTaskId) {
  const fs::path db = fs::temp_directory_path() / ("gaga_slurm_store_" + std::to_string(::getpid()) + ".db");
  fs::remove(db);
  {
    auto store = SlurmTaskStore::Open(db.string());
    ASSERT_TRUE(store.ok()) << store.status();
    SlurmTaskRow a{"a1", "owner1", "", 0, "gaga-a1", "", 0, 1, "", 0};
    SlurmTaskRow b{"b7", "owner2", "owner2.1", 3, "gaga-owner2.1", "99_3", 1, 2, "", 0};
    ASSERT_TRUE((*store)->Put(a).ok());
    ASSERT_TRUE((*store)->PutAll({b}).ok());
    a.slurm_id = "42";
    a.attempts = 1;
    a.state = 3;
    ASSERT_TRUE((*store)->Put(a).ok());  // replaces
  }
  auto store = SlurmTaskStore::Open(db.string());
  ASSERT_TRUE(store.ok()) << store.status();
  auto rows = (*store)->All();
  ASSERT_TRUE(rows.ok()) << rows.status();
  ASSERT_EQ(rows->size(), 2u);
  // Insertion order, also after an update.
  const SlurmTaskRow* a = &(*rows)[0];
  const SlurmTaskRow* b = &(*rows)[1];
  ASSERT_EQ(a->task_id, "a1");
  ASSERT_EQ(b->task_id, "b7");
  EXPECT_EQ(a->slurm_id, "42");
  EXPECT_EQ(a->attempts, 1);
  EXPECT_EQ(a->state, 3);
  EXPECT_GT(a->updated_ms, 0);
  EXPECT_EQ(b->batch, "owner2.1");
  EXPECT_EQ(b->index, 3);
  EXPECT_EQ(b->slurm_id, "99_3");
  EXPECT_EQ(b->job_name, "gaga-owner2.1");
  EXPECT_TRUE(*(*store)->Delete("a1"));
  EXPECT_FALSE(*(*store)->Delete("a1"));
  EXPECT_EQ((*store)->All()->size(), 1u);
  store->reset();
  fs::remove(db);
  fs::remove(db.string() + "-wal");
  fs::remove(db.string() + "-shm");
}

}  // namespace
}  // namespace gaga
