// The optimum in a job's result (gait.optimum_fitness, optimality_gap,
// optimum_is_bound, optimum_seconds) through the job runner: a bipedal job,
// a quadrupedal GA job (its optimum the exact quadrupedal one) and a
// quadrupedal job with ga.optimizer "exact", on the same spaces (an in-memory
// stage layer and a shared fore-list cache, as the server has).
#include <string>

#include <gtest/gtest.h>

#include "server/run/job_runner.h"
#include "server/run/memory_cache.h"
#include "server/spec/job_spec.h"
#include "storage/stage_cache.h"
#include "tests/storage/temp_db.h"

namespace gaga {
namespace {

absl::StatusOr<JobOutput> RunSpec(const std::string& json, MemoryCache* memory, QuadListCache* lists,
                                  StageCache* cache = nullptr) {
  absl::StatusOr<v1::JobSpec> spec = ParseJobSpecJson(json);
  if (!spec.ok()) return spec.status();
  absl::StatusOr<ResolvedJob> job = ResolveJobSpec(*spec, false);
  if (!job.ok()) return job.status();
  RunOptions options;
  options.threads = 2;
  options.memory = memory;
  options.quad_lists = lists;
  options.cache = cache;
  return RunJob(*job, options);
}

TEST(OptimumResult, ABipedalJobReportsTheOptimumAndItsTime) {
  MemoryCache memory(1 << 30);
  absl::StatusOr<JobOutput> out = RunSpec(
      R"({"model": "tyrannosaurus", "explore": {"angular_resolution_deg": 8}, "ga": {"population": 100,
          "iterations": 50}})", &memory, nullptr);
  ASSERT_TRUE(out.ok()) << out.status();
  const v1::GaitResult& g = out->result.gait();
  EXPECT_GT(g.optimum_fitness(), 0.0);
  EXPECT_FALSE(g.optimum_is_bound());
  EXPECT_GE(g.optimum_fitness(), g.fitness());
  EXPECT_GT(g.optimum_seconds(), 0.0);
  EXPECT_LE(g.optimum_seconds(), g.find_path_seconds());
}

TEST(OptimumResult, AQuadrupedalGaJobIsMeasuredAgainstTheExactOptimumTheExactOptimizerFinds) {
  MemoryCache memory(2ull << 30);
  QuadListCache lists;
  const std::string base = R"({"model": "apatosaurus", "explore": {"angular_resolution_deg": 10}, "quad": {},
      "animate": {"frames_per_cycle": 30}, )";
  absl::StatusOr<JobOutput> ga = RunSpec(base + R"("ga": {"population": 100, "iterations": 40, "seed": 2}})", &memory, &lists);
  ASSERT_TRUE(ga.ok()) << ga.status();
  const v1::GaitResult& g = ga->result.gait();
  ASSERT_GT(g.optimum_fitness(), 0.0);
  EXPECT_FALSE(g.optimum_is_bound()) << "a small space's exact search completes";
  EXPECT_GE(g.optimum_fitness(), g.fitness());
  EXPECT_EQ(g.optimality_gap(), g.optimum_fitness() - g.fitness());
  EXPECT_GT(g.optimum_seconds(), 0.0);
  EXPECT_EQ(g.stop_reason(), "iterations");
  // The fore gait reports the same optimum (the fitness is the combined one).
  EXPECT_EQ(ga->result.quad().fore_gait().optimum_fitness(), g.optimum_fitness());

  absl::StatusOr<JobOutput> exact = RunSpec(base + R"("ga": {"optimizer": "exact"}})", &memory, &lists);
  ASSERT_TRUE(exact.ok()) << exact.status();
  const v1::GaitResult& e = exact->result.gait();
  EXPECT_EQ(e.stop_reason(), "exact");
  EXPECT_EQ(e.fitness(), g.optimum_fitness());  // the optimum, bit for bit
  EXPECT_EQ(e.optimum_fitness(), e.fitness());
  EXPECT_FALSE(e.optimum_is_bound());
  EXPECT_EQ(e.optimality_gap(), 0.0);
  EXPECT_GT(e.optimum_seconds(), 0.0);
  EXPECT_EQ(e.iterations_run(), 0u);
  EXPECT_GT(exact->result.quad().fore_gait().fitness(), 0.0);

  // Without reporting the optimum, none is set.
  absl::StatusOr<JobOutput> off =
      RunSpec(base + R"("ga": {"population": 100, "iterations": 40, "seed": 2, "report_optimum": false}})", &memory, &lists);
  ASSERT_TRUE(off.ok()) << off.status();
  EXPECT_EQ(off->result.gait().optimum_fitness(), 0.0);
  EXPECT_EQ(off->result.gait().optimum_seconds(), 0.0);
  EXPECT_EQ(off->result.gait().fitness(), g.fitness());
}

// The quadrupedal optimum depends on the spaces, phase, pose grid, weights and
// targets, never on the GA: a study's repeats and GA sweeps compute it once
// (one stage cache entry) and report the same optimum; other weights get
// their own.
TEST(OptimumResult, TheQuadrupedalOptimumIsComputedOncePerProblemNotPerGaRun) {
  TempDbFile db("optimum_stage");
  absl::StatusOr<std::unique_ptr<StageCache>> cache = StageCache::Open(db.path());
  ASSERT_TRUE(cache.ok()) << cache.status();
  const std::string base = R"({"model": "apatosaurus", "explore": {"angular_resolution_deg": 10}, "quad": {},
      "animate": {"frames_per_cycle": 30}, )";
  auto entries = [&]() -> int64_t {
    absl::StatusOr<std::map<std::string, StageCounters>> stats = (*cache)->Stats();
    if (!stats.ok() || !stats->contains("quad_optimum")) return 0;
    return stats->at("quad_optimum").entries;
  };
  double optimum = 0, seconds = 0;
  for (const char* ga : {R"("ga": {"population": 100, "iterations": 40, "seed": 2}})",
                         R"("ga": {"population": 60, "iterations": 30, "seed": 5, "mutation": 2}})"}) {
    MemoryCache memory(2ull << 30);  // a fresh server's memory: the optimum comes from SQLite
    absl::StatusOr<JobOutput> out = RunSpec(base + ga, &memory, nullptr, cache->get());
    ASSERT_TRUE(out.ok()) << out.status();
    const v1::GaitResult& g = out->result.gait();
    ASSERT_GT(g.optimum_fitness(), 0.0);
    if (optimum == 0) {
      optimum = g.optimum_fitness();
      seconds = g.optimum_seconds();
    }
    EXPECT_EQ(g.optimum_fitness(), optimum);
    EXPECT_EQ(g.optimum_seconds(), seconds) << "the second run takes the stored search, not a new one";
    EXPECT_EQ(g.optimality_gap(), g.optimum_fitness() - g.fitness());
    EXPECT_EQ(entries(), 1);
  }
  MemoryCache memory(2ull << 30);
  absl::StatusOr<JobOutput> other = RunSpec(
      base + R"("ga": {"population": 60, "iterations": 30, "weights": {"fdof": 0.5}}})", &memory, nullptr, cache->get());
  ASSERT_TRUE(other.ok()) << other.status();
  EXPECT_EQ(entries(), 2);
  EXPECT_NE(other->result.gait().optimum_fitness(), optimum);
}

}  // namespace
}  // namespace gaga
