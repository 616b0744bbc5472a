// `gaga-server task` under a real Slurm: a 2-element `sbatch --array` on the
// one-node cluster that deploy/slurm/start-local.sh starts (the ctest fixture
// "slurm"), each element taking its task id from the spool's task list by
// SLURM_ARRAY_TASK_ID. Both results must match an in-process run of the same
// spec and seed bit for bit. Skips when Slurm is not installed.
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

#include "google/protobuf/util/message_differencer.h"
#include "server/run/job_runner.h"
#include "server/spec/job_spec.h"
#include "server/spool/spool.h"
#include "tests/server/process_util.h"

namespace gaga {
namespace {

namespace fs = std::filesystem;
using gaga::testing::ReadText;
using gaga::testing::RunProgram;

std::string Small(int seed) {
  return R"({"model": "tyrannosaurus", "explore": {"angular_resolution_deg": 8},
             "ga": {"population": 200, "iterations": 300, "seed": )" +
         std::to_string(seed) + "}}";
}

void StripTimings(v1::JobResult* r) {
  r->mutable_explore()->clear_seconds();
  r->mutable_organize()->clear_seconds();
  r->mutable_gait()->clear_find_path_seconds();
  r->mutable_gait()->clear_optimum_seconds();
  r->mutable_gait()->clear_animate_seconds();
  for (auto& s : *r->mutable_stages()) s.clear_seconds(), s.clear_cached();
  r->clear_provenance();  // when and where it ran (server/run/provenance.h)
}

class SlurmTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists("/usr/bin/sbatch") || !fs::exists("/usr/bin/sinfo")) {
      GTEST_SKIP() << "Slurm is not installed (apt-get install slurm-wlm munge)";
    }
    dir_ = fs::temp_directory_path() / ("gaga_slurm_test_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_ / "spool");
    ASSERT_EQ(RunProgram({"/usr/bin/sinfo", "-h", "-o", "%T"}, (dir_ / "sinfo.log").string()), 0)
        << "Slurm is installed but not running: deploy/slurm/start-local.sh (ctest runs it as slurm_start)\n"
        << ReadText((dir_ / "sinfo.log.err").string());
  }
  void TearDown() override {
    if (!dir_.empty()) fs::remove_all(dir_);
  }
  fs::path dir_;
};

TEST_F(SlurmTest, ATwoElementArrayRunsBothTasksFromTheSpool) {
  absl::StatusOr<Spool> spool = Spool::Open((dir_ / "spool").string());
  ASSERT_TRUE(spool.ok()) << spool.status();
  const std::vector<std::string> ids = {"seed1", "seed2"};
  ASSERT_TRUE(spool->WriteTaskSpec(ids[0], *ParseJobSpecJson(Small(1))).ok());
  ASSERT_TRUE(spool->WriteTaskSpec(ids[1], *ParseJobSpecJson(Small(2))).ok());
  absl::StatusOr<fs::path> list = spool->WriteTaskList("pair", ids);
  ASSERT_TRUE(list.ok()) << list.status();
  const fs::path script = dir_ / "task.sbatch";
  std::ofstream(script) << "#!/bin/sh\nexec " << GAGA_SERVER_BIN << " task --spool " << spool->root().string()
                        << " --task-list " << list->string() << "\n";
  fs::permissions(script, fs::perms::owner_all);
  const std::string log = (dir_ / "sbatch.log").string();
  const int rc = RunProgram({"/usr/bin/sbatch", "--wait", "--parsable", "--array=0-1", "--cpus-per-task=1",
                             "--job-name=gaga-test", "--time=10", "--chdir=" + dir_.string(),
                             "--output=" + (dir_ / "slurm-%A_%a.out").string(), script.string()},
                            log);
  const std::string slurm_id = ReadText(log).substr(0, ReadText(log).find_first_of(";\n"));
  std::string task_logs;
  for (const auto& e : fs::directory_iterator(dir_))
    if (e.path().filename().string().starts_with("slurm-")) task_logs += ReadText(e.path().string());
  ASSERT_EQ(rc, 0) << ReadText(log) << ReadText(log + ".err") << task_logs;
  ASSERT_FALSE(slurm_id.empty());

  for (int i = 0; i < 2; ++i) {
    auto outcome = spool->ReadOutcome(ids[i]);
    ASSERT_TRUE(outcome.ok() && outcome->has_value()) << ids[i] << " has no outcome\n" << task_logs;
    EXPECT_TRUE((*outcome)->succeeded) << (*outcome)->message;
    // Slurm's job id of the array element (SLURM_JOB_ID), on this node.
    EXPECT_FALSE((*outcome)->slurm_job_id.empty());
    absl::StatusOr<v1::JobResult> from_slurm = spool->ReadResult(ids[i]);
    ASSERT_TRUE(from_slurm.ok()) << from_slurm.status();
    EXPECT_EQ(from_slurm->explore().threads(), 1u) << "--cpus-per-task did not reach the task";
    // The same spec and seed in-process (1 thread, as the task had).
    absl::StatusOr<JobOutput> local = RunJob(*ResolveJobSpec(*ParseJobSpecJson(Small(i + 1)), false), {1, {}, nullptr});
    ASSERT_TRUE(local.ok()) << local.status();
    v1::JobResult a = local->result, b = *from_slurm;
    StripTimings(&a);
    StripTimings(&b);
    std::string diff;
    google::protobuf::util::MessageDifferencer d;
    d.ReportDifferencesToString(&diff);
    EXPECT_TRUE(d.Compare(a, b)) << ids[i] << ": " << diff;
  }
  // Different seeds, different gaits: the array elements ran different tasks.
  EXPECT_NE(spool->ReadResult(ids[0])->gait().keyframes(0).DebugString() +
                std::to_string(spool->ReadResult(ids[0])->gait().fitness()),
            spool->ReadResult(ids[1])->gait().keyframes(0).DebugString() +
                std::to_string(spool->ReadResult(ids[1])->gait().fitness()));
  // The first element computed the spaces; at least one of them reused or
  // shared them through the spool (they ran concurrently or one after the other).
  const auto o0 = **spool->ReadOutcome(ids[0]), o1 = **spool->ReadOutcome(ids[1]);
  EXPECT_GE(o0.new_blobs.size() + o1.new_blobs.size(), 2u);
  EXPECT_TRUE(fs::exists(spool->root() / "blobs"));
}

}  // namespace
}  // namespace gaga
