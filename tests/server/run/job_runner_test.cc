// The job runner: against a real SQLite stage cache that refuses the job's
// blobs (storing a stage is best effort, so the job still succeeds), and with
// the in-memory layer serving every cached stage of a bipedal job.
#include "server/run/job_runner.h"

#include <string>

#include <gtest/gtest.h>

#include "google/protobuf/util/message_differencer.h"
#include "server/run/memory_cache.h"
#include "server/spec/job_spec.h"
#include "storage/stage_cache.h"
#include "tests/storage/temp_db.h"

namespace gaga {
namespace {

TEST(JobRunner, AStageTheCacheCannotStoreLeavesTheJobSucceedingUncached) {
  const TempDbFile db("gaga_job_runner");
  CacheOptions cache_options;
  cache_options.max_blob_bytes = 1000;  // far below the explored (and organized) space
  auto cache = StageCache::Open(db.path(), cache_options);
  ASSERT_TRUE(cache.ok()) << cache.status();
  auto spec = ParseJobSpecJson(R"({"model": "tyrannosaurus", "explore": {"angular_resolution_deg": 8}})");
  ASSERT_TRUE(spec.ok()) << spec.status();
  auto job = ResolveJobSpec(*spec, false);
  ASSERT_TRUE(job.ok()) << job.status();
  RunOptions options;
  options.threads = 2;
  options.cache = cache->get();
  for (int run = 0; run < 2; ++run) {
    SCOPED_TRACE(::testing::Message() << "run " << run);
    absl::StatusOr<JobOutput> out = RunJob(*job, options);
    ASSERT_TRUE(out.ok()) << out.status();
    ASSERT_GE(out->result.stages_size(), 2);
    EXPECT_EQ(out->result.stages(0).stage(), "explore");
    EXPECT_FALSE(out->result.stages(0).cached()) << "nothing was stored, so nothing is served";
    EXPECT_EQ(out->result.stages(1).stage(), "organize");
    EXPECT_FALSE(out->result.stages(1).cached());
    EXPECT_GT(out->result.gait().fitness(), 0.0);
  }
  auto stats = (*cache)->Stats();
  ASSERT_TRUE(stats.ok());
  EXPECT_EQ((*stats)["explore"].entries, 0);
  EXPECT_EQ((*stats)["organize"].entries, 0);
  cache->reset();
}

// The results of two runs with their timings and provenance cleared.
v1::JobResult WithoutTimings(v1::JobResult r) {
  r.clear_stages();
  r.clear_provenance();
  r.mutable_explore()->clear_seconds();
  r.mutable_explore()->clear_threads();
  r.mutable_organize()->clear_seconds();
  r.mutable_gait()->clear_find_path_seconds();
  r.mutable_gait()->clear_optimum_seconds();
  r.mutable_gait()->clear_animate_seconds();
  return r;
}

TEST(JobRunner, ABipedJobAfterAnotherOnTheSameLimbIsServedFromMemory) {
  auto spec = ParseJobSpecJson(R"({"model": "tyrannosaurus", "explore": {"angular_resolution_deg": 8},
                                   "ga": {"iterations": 50, "seed": 3}})");
  ASSERT_TRUE(spec.ok()) << spec.status();
  auto job = ResolveJobSpec(*spec, false);
  ASSERT_TRUE(job.ok()) << job.status();
  MemoryCache memory(size_t{1} << 30);
  RunOptions options;
  options.threads = 2;
  options.memory = &memory;  // no SQLite cache: only memory can serve a stage
  absl::StatusOr<JobOutput> first = RunJob(*job, options);
  ASSERT_TRUE(first.ok()) << first.status();
  ASSERT_GE(first->result.stages_size(), 2);
  EXPECT_FALSE(first->result.stages(0).cached());
  EXPECT_GT(memory.bytes(), 0u) << "the explored space is kept";
  absl::StatusOr<JobOutput> second = RunJob(*job, options);
  ASSERT_TRUE(second.ok()) << second.status();
  ASSERT_GE(second->result.stages_size(), 2);
  EXPECT_EQ(second->result.stages(0).stage(), "explore");
  EXPECT_TRUE(second->result.stages(0).cached()) << "explore from memory";
  EXPECT_EQ(second->result.stages(1).stage(), "organize");
  EXPECT_TRUE(second->result.stages(1).cached()) << "organize from memory";
  EXPECT_EQ(second->result.explore().cache_key(), first->result.explore().cache_key());
  EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(WithoutTimings(first->result),
                                                                 WithoutTimings(second->result)))
      << "served from memory, the result is the computed one";
  ASSERT_EQ(second->exports.size(), first->exports.size());
  for (size_t i = 0; i < first->exports.size(); ++i) {
    if (first->exports[i].first == "animation.csv") EXPECT_EQ(second->exports[i].second, first->exports[i].second);
  }
}

}  // namespace
}  // namespace gaga
