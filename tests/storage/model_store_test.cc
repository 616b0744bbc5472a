// storage/ModelStore over a real SQLite file shared with the job records and
// the stage cache.
#include "storage/model_store.h"

#include <atomic>
#include <filesystem>
#include <thread>

#include <gtest/gtest.h>

#include "storage/job_store.h"
#include "storage/stage_cache.h"

namespace gaga {
namespace {

class ModelStoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    path_ = (std::filesystem::temp_directory_path() /
             ("gaga_model_store_" + std::to_string(::getpid()) + "_" +
              ::testing::UnitTest::GetInstance()->current_test_info()->name() + ".db"))
                .string();
    Clean();
  }
  void TearDown() override { Clean(); }
  void Clean() {
    for (const char* suffix : {"", "-wal", "-shm"}) std::filesystem::remove(path_ + suffix);
  }
  std::string path_;
};

StoredModel Model(const std::string& name, const std::string& content) {
  return {Sha256Hex(content), name, "textproto", content, 1234};
}

TEST_F(ModelStoreTest, InsertFindListDeleteAndReopen) {
  {
    auto store = ModelStore::Open(path_);
    ASSERT_TRUE(store.ok()) << store.status();
    ASSERT_TRUE((*store)->Insert(Model("zeta", "name: \"zeta\"")).ok());
    ASSERT_TRUE((*store)->Insert(Model("alpha", std::string("bytes\0with a nul", 16))).ok());
    auto by_name = (*store)->FindByName("alpha");
    ASSERT_TRUE(by_name.ok() && *by_name);
    EXPECT_EQ((*by_name)->content, std::string("bytes\0with a nul", 16));  // stored exactly
    EXPECT_EQ((*by_name)->upload_time_ms, 1234);
    auto by_hash = (*store)->FindBySha256(Sha256Hex("name: \"zeta\""));
    ASSERT_TRUE(by_hash.ok() && *by_hash);
    EXPECT_EQ((*by_hash)->name, "zeta");
    EXPECT_FALSE(*(*store)->FindByName("nope"));
    // A taken name or file is ALREADY_EXISTS and names the stored entry.
    const absl::Status dup_name = (*store)->Insert(Model("zeta", "other"));
    EXPECT_EQ(dup_name.code(), absl::StatusCode::kAlreadyExists);
    EXPECT_NE(dup_name.message().find("zeta"), std::string::npos);
    const absl::Status dup_file = (*store)->Insert(Model("beta", "name: \"zeta\""));
    EXPECT_EQ(dup_file.code(), absl::StatusCode::kAlreadyExists);
    EXPECT_NE(dup_file.message().find("'zeta'"), std::string::npos);
  }
  // The same file holds the job records and the stage cache too.
  ASSERT_TRUE(JobStore::Open(path_).ok());
  ASSERT_TRUE(StageCache::Open(path_).ok());
  auto store = ModelStore::Open(path_);
  ASSERT_TRUE(store.ok());
  auto list = (*store)->List();
  ASSERT_TRUE(list.ok());
  ASSERT_EQ(list->size(), 2u);
  EXPECT_EQ((*list)[0].name, "alpha");  // by name
  EXPECT_EQ((*list)[1].name, "zeta");
  EXPECT_TRUE(*(*store)->Delete(Sha256Hex("name: \"zeta\"")));
  EXPECT_FALSE(*(*store)->Delete(Sha256Hex("name: \"zeta\"")));
  EXPECT_EQ((*store)->List()->size(), 1u);
}

TEST_F(ModelStoreTest, ConcurrentInsertsOfOneNameStoreOne) {
  auto store = ModelStore::Open(path_);
  ASSERT_TRUE(store.ok());
  std::atomic<int> ok{0}, exists{0};
  std::vector<std::thread> threads;
  for (int i = 0; i < 8; ++i) {
    threads.emplace_back([&, i] {
      const absl::Status s = (*store)->Insert(Model("same", "content " + std::to_string(i)));
      (s.ok() ? ok : exists) += s.ok() || s.code() == absl::StatusCode::kAlreadyExists;
    });
  }
  for (auto& t : threads) t.join();
  EXPECT_EQ(ok.load(), 1);
  EXPECT_EQ(exists.load(), 7);
  EXPECT_EQ((*store)->List()->size(), 1u);
}

}  // namespace
}  // namespace gaga
