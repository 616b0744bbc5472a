// The Slurm executor's array API (server/slurm/slurm_executor.h), the mechanism a
// study parent uses for its children, driven directly on the real one-node
// cluster (ctest fixture "slurm"), with the real gaga-server as the worker:
//   - N tasks go in as one sbatch --array (after a one-element leader that
//     computes the shared spaces once), each element's state is visible, and
//     every result matches an in-process run of the same spec and seed;
//   - cancelling the owner cancels every element in Slurm;
//   - an element killed with scancel --signal=KILL is submitted again alone
//     and the array completes;
//   - a new executor on the same database (a restarted server) reattaches to
//     a running array without submitting anything, and collects each result
//     once.
// Skips when Slurm is not installed.
#include "server/slurm/slurm_executor.h"

#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <regex>
#include <set>
#include <sstream>
#include <thread>

#include <gtest/gtest.h>

#include "server/run/job_runner.h"
#include "server/spec/job_spec.h"
#include "storage/stage_cache.h"
#include "tests/deploy/slurm_test_util.h"
#include "tests/server/process_util.h"
#include "tests/server/rest_json.h"

namespace gaga {
namespace {

namespace fs = std::filesystem;
using namespace gaga::testing;  // the shared server and Slurm test helpers


std::string Master(const std::string& slurm_id) { return slurm_id.substr(0, slurm_id.find('_')); }

bool Terminal(TaskState s) {
  return s == TaskState::kSucceeded || s == TaskState::kFailed || s == TaskState::kCancelled;
}

// Specs and their resolutions, kept alive for the requests that point at them.
struct Batch {
  std::vector<v1::JobSpec> specs;
  std::vector<ResolvedJob> jobs;
  std::vector<TaskRequest> requests;
  Batch(const std::string& prefix, const std::vector<std::string>& json) {
    for (const std::string& j : json) specs.push_back(*ParseJobSpecJson(j));
    for (const v1::JobSpec& s : specs) jobs.push_back(*ResolveJobSpec(s, false));
    for (size_t i = 0; i < specs.size(); ++i)
      requests.push_back({prefix + "-" + std::to_string(i), specs[i], &jobs[i]});
  }
};

class SlurmArrayTest : public gaga::testing::SlurmTest {
 protected:
  SlurmArrayTest() : SlurmTest("gaga_slurm_array_") {}
  void SetUp() override {
    SlurmTest::SetUp();
    if (IsSkipped() || HasFatalFailure()) return;
    auto cache = StageCache::Open(db());
    ASSERT_TRUE(cache.ok()) << cache.status();
    cache_ = *std::move(cache);
    settings_.spool = (dir_ / "spool").string();
    settings_.worker = GAGA_SERVER_BIN;
    settings_.cpus_per_task = 1;
    settings_.poll_ms = 200;
    settings_.array_limit = 4;
    settings_.retries = 2;
  }
  void TearDown() override {
    cache_.reset();
    SlurmTest::TearDown();
  }
  std::string db() const { return (dir_ / "gaga.db").string(); }
  std::unique_ptr<SlurmExecutor> Make() {
    auto e = SlurmExecutor::Create(settings_, db(), cache_.get(), nullptr, nullptr);
    EXPECT_TRUE(e.ok()) << e.status();
    return e.ok() ? *std::move(e) : nullptr;
  }
  // Waits until `pred(tasks)` holds for `owner`'s tasks; returns them.
  template <typename P>
  std::vector<TaskStatus> WaitFor(SlurmExecutor& e, const std::string& owner, double timeout_s, P pred) {
    const auto t0 = std::chrono::steady_clock::now();
    uint64_t v = 0;
    std::vector<TaskStatus> tasks = e.Tasks(owner);
    while (!pred(tasks) && std::chrono::steady_clock::now() - t0 < std::chrono::duration<double>(timeout_s)) {
      v = e.WaitForChange(owner, v, 500);
      tasks = e.Tasks(owner);
    }
    return tasks;
  }
  std::vector<TaskStatus> WaitAllEnded(SlurmExecutor& e, const std::string& owner, double timeout_s = 180) {
    return WaitFor(e, owner, timeout_s, [](const std::vector<TaskStatus>& ts) {
      for (const auto& t : ts)
        if (!Terminal(t.state)) return false;
      return !ts.empty();
    });
  }
  static v1::JobResult InProcess(const ResolvedJob& job) {
    absl::StatusOr<JobOutput> out = RunJob(job, {1, {}, nullptr});
    EXPECT_TRUE(out.ok()) << out.status();
    return out.ok() ? out->result : v1::JobResult();
  }

  std::unique_ptr<StageCache> cache_;
  SlurmSettings settings_;
};

TEST_F(SlurmArrayTest, AnArraySharesItsSpacesComputedOnceAndMatchesInProcessRuns) {
  std::unique_ptr<SlurmExecutor> e = Make();
  ASSERT_TRUE(e);
  Batch b("a", {TyrannosaurusSpec(1), TyrannosaurusSpec(2), TyrannosaurusSpec(3), TyrannosaurusSpec(4)});
  ASSERT_TRUE(e->SubmitTasks("study-a", b.requests).ok());
  // A leader (element 0) computes the spaces; the rest are one array after it.
  EXPECT_EQ(e->sbatch_count(), 2);
  std::vector<TaskStatus> tasks = e->Tasks("study-a");
  ASSERT_EQ(tasks.size(), 4u);
  std::set<std::string> follower_masters;
  for (size_t i = 0; i < tasks.size(); ++i) {
    EXPECT_EQ(tasks[i].task_id, b.requests[i].task_id);
    ASSERT_FALSE(tasks[i].scheduler_id.empty());
    EXPECT_EQ(tasks[i].scheduler_id.substr(tasks[i].scheduler_id.find('_') + 1), std::to_string(i)) << tasks[i].scheduler_id;
    if (i > 0) follower_masters.insert(Master(tasks[i].scheduler_id));
  }
  ASSERT_EQ(follower_masters.size(), 1u);
  EXPECT_NE(*follower_masters.begin(), Master(tasks[0].scheduler_id));

  tasks = WaitAllEnded(*e, "study-a");
  for (size_t i = 0; i < tasks.size(); ++i) {
    ASSERT_EQ(tasks[i].state, TaskState::kSucceeded) << tasks[i].task_id << ": " << tasks[i].error;
    EXPECT_EQ(tasks[i].attempts, 1);
    absl::StatusOr<JobOutput> out = e->Collect(tasks[i].task_id);
    ASSERT_TRUE(out.ok()) << out.status();
    EXPECT_EQ(Stripped(out->result).SerializeAsString(), Stripped(InProcess(b.jobs[i])).SerializeAsString())
        << tasks[i].task_id;
    EXPECT_FALSE(out->exports.empty());
    // Computed once: by the leader; the others read them from the spool.
    for (const auto& st : out->result.stages()) {
      if (st.stage() == "explore" || st.stage() == "organize") {
        EXPECT_EQ(st.cached(), i > 0) << i << " " << st.stage();
      }
    }
  }
  EXPECT_EQ(e->collected_count(), 4);
  const auto stats = cache_->Stats();
  ASSERT_TRUE(stats.ok());
  EXPECT_EQ(stats->at("explore").entries, 1);
  EXPECT_EQ(stats->at("organize").entries, 1);

  // Submitting the same children again (a restarted parent) submits nothing,
  // and collecting again ingests nothing more.
  ASSERT_TRUE(e->SubmitTasks("study-a", b.requests).ok());
  EXPECT_EQ(e->sbatch_count(), 2);
  ASSERT_TRUE(e->Collect(tasks[1].task_id).ok());
  EXPECT_EQ(e->collected_count(), 4);

  // Released children leave the records and the spool.
  for (const auto& t : tasks) e->ReleaseTask(t.task_id);
  WaitFor(*e, "study-a", 10, [](const std::vector<TaskStatus>& ts) { return ts.empty(); });
  EXPECT_TRUE(e->Tasks("study-a").empty());
  EXPECT_FALSE(fs::exists(dir_ / "spool" / "tasks" / "a-0"));
  EXPECT_TRUE(fs::exists(dir_ / "spool" / "blobs"));
}

TEST_F(SlurmArrayTest, CancellingTheOwnerCancelsEveryElementInSlurm) {
  std::unique_ptr<SlurmExecutor> e = Make();
  ASSERT_TRUE(e);
  Batch b("b", {TyrannosaurusSpec(1, 1000, 2000000), TyrannosaurusSpec(2, 1000, 2000000), TyrannosaurusSpec(3, 1000, 2000000)});
  ASSERT_TRUE(e->SubmitTasks("study-b", b.requests).ok());
  auto tasks = WaitFor(*e, "study-b", 60, [](const std::vector<TaskStatus>& ts) {
    for (const auto& t : ts)
      if (t.state == TaskState::kRunning) return true;
    return false;
  });
  ASSERT_EQ(tasks.size(), 3u);
  ASSERT_TRUE(e->Cancel("study-b").ok());
  tasks = e->Tasks("study-b");
  for (const auto& t : tasks) {
    EXPECT_EQ(t.state, TaskState::kCancelled) << t.task_id;
    std::string state;
    PollUntil(10, [&] {
      // Cancelled pending elements fold into their array's own record.
      state = SlurmState(t.scheduler_id);
      if (state.empty()) state = SlurmState(Master(t.scheduler_id));
      return state == "CANCELLED";
    });
    EXPECT_EQ(state, "CANCELLED") << t.scheduler_id;
  }
  EXPECT_FALSE(e->Collect(tasks[0].task_id).ok());
}

TEST_F(SlurmArrayTest, AKilledElementIsSubmittedAgainAndTheArrayCompletes) {
  std::unique_ptr<SlurmExecutor> e = Make();
  ASSERT_TRUE(e);
  Batch b("c", {TyrannosaurusSpec(1, 1000, 60000), TyrannosaurusSpec(2, 1000, 60000), TyrannosaurusSpec(3, 1000, 60000)});
  ASSERT_TRUE(e->SubmitTasks("study-c", b.requests).ok());
  auto tasks = WaitFor(*e, "study-c", 90, [](const std::vector<TaskStatus>& ts) {
    return ts.size() == 3 && ts[1].state == TaskState::kRunning && ts[1].stage == "find_path";
  });
  ASSERT_EQ(tasks[1].state, TaskState::kRunning);
  const std::string killed = tasks[1].scheduler_id;
  ASSERT_EQ(RunProgram({"/usr/bin/scancel", "--signal=KILL", killed}, (dir_ / "scancel.log").string()), 0);

  tasks = WaitAllEnded(*e, "study-c");
  for (const auto& t : tasks) ASSERT_EQ(t.state, TaskState::kSucceeded) << t.task_id << ": " << t.error;
  EXPECT_EQ(tasks[0].attempts, 1);
  EXPECT_EQ(tasks[1].attempts, 2);
  EXPECT_EQ(tasks[2].attempts, 1);
  EXPECT_NE(tasks[1].scheduler_id, killed);
  EXPECT_EQ(tasks[1].scheduler_id.substr(tasks[1].scheduler_id.find('_')), "_1") << tasks[1].scheduler_id;
  EXPECT_NE(tasks[1].reason.find("Slurm job " + killed + " ended"), std::string::npos) << tasks[1].reason;
  absl::StatusOr<JobOutput> out = e->Collect(tasks[1].task_id);
  ASSERT_TRUE(out.ok()) << out.status();
  EXPECT_EQ(Stripped(out->result).SerializeAsString(), Stripped(InProcess(b.jobs[1])).SerializeAsString());
}

TEST_F(SlurmArrayTest, ARestartedExecutorReattachesToARunningArray) {
  Batch b("d", {TyrannosaurusSpec(1, 1000, 60000), TyrannosaurusSpec(2, 1000, 60000), TyrannosaurusSpec(3, 1000, 60000)});
  std::vector<std::string> before;
  {
    std::unique_ptr<SlurmExecutor> e = Make();
    ASSERT_TRUE(e);
    ASSERT_TRUE(e->SubmitTasks("study-d", b.requests).ok());
    for (const auto& t : e->Tasks("study-d")) {
      ASSERT_FALSE(t.scheduler_id.empty());
      before.push_back(t.scheduler_id);
    }
  }  // detached: the array runs on
  std::unique_ptr<SlurmExecutor> e = Make();
  ASSERT_TRUE(e);
  std::vector<TaskStatus> tasks = e->Tasks("study-d");
  ASSERT_EQ(tasks.size(), 3u);
  for (size_t i = 0; i < tasks.size(); ++i) EXPECT_EQ(tasks[i].scheduler_id, before[i]);
  ASSERT_TRUE(e->SubmitTasks("study-d", b.requests).ok());
  EXPECT_EQ(e->sbatch_count(), 0);
  tasks = WaitAllEnded(*e, "study-d");
  for (size_t i = 0; i < tasks.size(); ++i) {
    ASSERT_EQ(tasks[i].state, TaskState::kSucceeded) << tasks[i].task_id << ": " << tasks[i].error;
    EXPECT_EQ(tasks[i].scheduler_id, before[i]);
    EXPECT_EQ(tasks[i].attempts, 1);
    ASSERT_TRUE(e->Collect(tasks[i].task_id).ok());
  }
  EXPECT_EQ(e->collected_count(), 3);
  EXPECT_EQ(e->sbatch_count(), 0);
}

}  // namespace
}  // namespace gaga
