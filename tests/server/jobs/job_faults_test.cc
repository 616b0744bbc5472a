// The job manager under faults, in-process over a real SQLite file: stages
// that throw (through a test Executor, and a stage store that throws under
// the real LocalExecutor), a disk that stops taking writes while a job runs
// (a real file size limit, tests/storage/disk_faults.h), and jobs found
// RUNNING at start after the server stopped once or twice while running them.
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <filesystem>
#include <mutex>
#include <new>
#include <stdexcept>
#include <thread>

#include <gtest/gtest.h>

#include "google/protobuf/util/json_util.h"
#include "server/jobs/executor.h"
#include "server/jobs/job_manager.h"
#include "storage/job_store.h"
#include "storage/stage_store.h"
#include "tests/storage/disk_faults.h"

#include "tests/server/small_job.h"

namespace gaga {
namespace {

using testing::ScopedFileSizeLimit;

// A small job spec; `seed` tells the test executor what to do.
v1::JobSpec Spec(int seed) { return SmallJobSpec(seed); }

v1::JobSpec StudySpec(int seed, int repeats) {
  v1::JobSpec spec;
  *spec.mutable_base() = Spec(seed);
  spec.set_repeats(static_cast<uint32_t>(repeats));
  return spec;
}

enum Seed {
  kSucceeds = 1,      // returns a result and an export
  kBadAlloc = 2,      // throws std::bad_alloc
  kLengthError = 3,   // throws std::length_error
  kRuntimeError = 4,  // throws std::runtime_error
  kThrowsInt = 5,     // throws an int
  kGated = 10,        // waits for Release(), then succeeds
};

// Runs "jobs" without stages, as their ga.seed says (see Seed).
class FaultyExecutor : public Executor {
 public:
  const char* name() const override { return "faulty"; }
  bool runs_in_process() const override { return true; }
  absl::StatusOr<JobOutput> Run(const ExecutionRequest& request) override {
    ++runs_;
    switch (request.spec.ga().seed()) {
      case kBadAlloc: throw std::bad_alloc();
      case kLengthError: throw std::length_error("vector::_M_default_append");
      case kRuntimeError: throw std::runtime_error("a stage broke");
      case kThrowsInt: throw 42;
      case kGated: {
        std::unique_lock lock(mu_);
        cv_.wait(lock, [&] { return open_; });
        break;
      }
      default: break;
    }
    JobOutput out;
    out.result.set_model(absl::StrCat("ran ", request.job_id));
    out.exports = {{"a.csv", "1,2\n"}};
    return out;
  }
  void Release() {
    std::lock_guard lock(mu_);
    open_ = true;
    cv_.notify_all();
  }
  int runs() const { return runs_; }

 private:
  std::atomic<int> runs_{0};
  std::mutex mu_;
  std::condition_variable cv_;
  bool open_ = false;
};

class JobFaultsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() / ("gaga_job_faults_" + std::to_string(::getpid()) + "_" +
                                                     ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
    store_ = *JobStore::Open(Db());
  }
  void TearDown() override {
    if (jobs_) jobs_->Shutdown();
    jobs_.reset();
    store_.reset();
    std::filesystem::remove_all(dir_);
  }
  std::string Db() const { return (dir_ / "gaga.db").string(); }
  void StartManager(int workers = 1) {
    JobManagerOptions o;
    o.workers = workers;
    o.executor = &executor_;
    o.max_retry_seconds = 1.0;
    auto m = JobManager::Create(store_.get(), nullptr, o);
    ASSERT_TRUE(m.ok()) << m.status();
    jobs_ = *std::move(m);
    jobs_->Start();
  }
  std::string Submit(const v1::JobSpec& spec) {
    v1::SubmitJobRequest req;
    *req.mutable_spec() = spec;
    absl::StatusOr<v1::Job> job = jobs_->Submit(req);
    EXPECT_TRUE(job.ok()) << job.status();
    return job.ok() ? job->id() : "";
  }
  // Polls until `done(job)` holds (at most `seconds`); the last job seen.
  template <typename Done>
  v1::Job WaitFor(const std::string& id, Done&& done, double seconds = 30) {
    const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
    v1::Job job;
    while (std::chrono::steady_clock::now() < until) {
      absl::StatusOr<v1::Job> j = jobs_->Get(id);
      if (j.ok()) job = *j;
      if (j.ok() && done(job)) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return job;
  }
  v1::Job WaitForEnd(const std::string& id) {
    return WaitFor(id, [](const v1::Job& j) {
      return j.state() == v1::SUCCEEDED || j.state() == v1::FAILED || j.state() == v1::CANCELLED;
    });
  }
  std::filesystem::path dir_;
  FaultyExecutor executor_;
  std::unique_ptr<JobStore> store_;
  std::unique_ptr<JobManager> jobs_;
};

TEST_F(JobFaultsTest, StagesThatThrowFailTheirJobAndTheWorkerGoesOn) {
  StartManager(/*workers=*/1);  // one worker thread sees every exception
  struct Case {
    Seed seed;
    const char* code;
    const char* text;
  };
  for (const Case& c : {Case{kBadAlloc, "RESOURCE_EXHAUSTED", "std::bad_alloc"},
                        Case{kLengthError, "RESOURCE_EXHAUSTED", "vector::_M_default_append"},
                        Case{kRuntimeError, "INTERNAL", "a stage broke"},
                        Case{kThrowsInt, "INTERNAL", "unknown type"}}) {
    const v1::Job job = WaitForEnd(Submit(Spec(c.seed)));
    EXPECT_EQ(job.state(), v1::FAILED) << c.text;
    EXPECT_EQ(job.error().code(), c.code) << c.text;
    EXPECT_NE(job.error().message().find(c.text), std::string::npos) << job.error().message();
    // Stored as it is shown.
    auto row = store_->Get(job.id());
    ASSERT_TRUE(row.ok() && row->has_value());
    EXPECT_EQ((*row)->state, v1::FAILED);
  }
  const v1::Job ok = WaitForEnd(Submit(Spec(kSucceeds)));
  EXPECT_EQ(ok.state(), v1::SUCCEEDED);
  EXPECT_EQ(jobs_->Result(ok.id())->model(), "ran " + ok.id());
}

TEST_F(JobFaultsTest, AStudyWhoseChildrenThrowFailsWithThemAndTheServerGoesOn) {
  StartManager(/*workers=*/2);
  // Repeats run seeds 2 and 3: bad_alloc and length_error.
  const v1::Job study = WaitForEnd(Submit(StudySpec(kBadAlloc, 2)));
  EXPECT_EQ(study.state(), v1::FAILED);
  EXPECT_NE(study.error().message().find("none of its 2 child jobs succeeded"), std::string::npos)
      << study.error().message();
  EXPECT_NE(study.error().message().find("RESOURCE_EXHAUSTED"), std::string::npos) << study.error().message();
  for (int i = 0; i < 2; ++i) {
    const v1::Job child = *jobs_->Get(absl::StrCat(study.id(), "-0000", i));
    EXPECT_EQ(child.state(), v1::FAILED);
    EXPECT_EQ(child.error().code(), "RESOURCE_EXHAUSTED") << child.error().message();
  }
  EXPECT_EQ(WaitForEnd(Submit(Spec(kSucceeds))).state(), v1::SUCCEEDED);
}

// A stage store whose reads throw, as an allocation in a stage would.
class ThrowingStageStore : public StageStore {
 public:
  absl::StatusOr<std::optional<std::string>> Get(const std::string&, const std::string&) override {
    throw std::bad_alloc();
  }
  absl::Status Put(const std::string&, const std::string&, const std::string&, std::string_view) override {
    return absl::OkStatus();
  }
  absl::StatusOr<bool> Erase(const std::string&) override { return false; }
};

TEST_F(JobFaultsTest, TheLocalExecutorReturnsAStageExceptionAsTheJobsStatus) {
  ThrowingStageStore throwing;
  LocalExecutor local(&throwing, size_t{64} << 20);
  absl::StatusOr<ResolvedJob> resolved = ResolveJobSpec(Spec(kSucceeds), false, nullptr);
  ASSERT_TRUE(resolved.ok()) << resolved.status();
  std::atomic<bool> cancelled{false};
  ExecutionRequest request;
  request.job_id = "j";
  request.spec = Spec(kSucceeds);
  request.job = &*resolved;
  request.cancelled = &cancelled;
  absl::StatusOr<JobOutput> out = local.Run(request);  // returns: does not throw
  EXPECT_EQ(out.status().code(), absl::StatusCode::kResourceExhausted) << out.status();
  EXPECT_NE(out.status().message().find("job runner"), std::string::npos) << out.status();
  EXPECT_TRUE(local.runs_in_process());
}

TEST_F(JobFaultsTest, AnOutcomeTheDiskRefusesIsHeldAndStoredOnceItTakesWritesAgain) {
  StartManager(/*workers=*/1);
  const std::string gated = Submit(Spec(kGated));
  ASSERT_EQ(WaitFor(gated, [](const v1::Job& j) { return j.state() == v1::RUNNING; }).state(), v1::RUNNING);
  const std::string queued = Submit(Spec(kSucceeds));  // behind it on the one worker
  ScopedFileSizeLimit full(1);  // from here no write of the database reaches the disk
  executor_.Release();
  const v1::Job ended = WaitFor(gated, [](const v1::Job& j) { return j.state() != v1::RUNNING; });
  ASSERT_EQ(ended.state(), v1::SUCCEEDED) << "not stuck RUNNING";
  EXPECT_NE(ended.progress().detail().find("not stored yet"), std::string::npos) << ended.progress().detail();
  EXPECT_NE(ended.progress().detail().find("file size limit"), std::string::npos) << ended.progress().detail();
  // Its result and export are served from memory meanwhile.
  absl::StatusOr<v1::JobResult> result = jobs_->Result(gated);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->model(), "ran " + gated);
  EXPECT_EQ(jobs_->GetExport(gated, "a.csv")->data(), "1,2\n");
  // Health says why no work is taken, and submits are refused clearly.
  const JobManagerHealth h = jobs_->Health();
  EXPECT_FALSE(h.accepting_work);
  EXPECT_EQ(h.reason.code(), absl::StatusCode::kResourceExhausted) << h.reason;
  EXPECT_NE(h.reason.message().find("the database " + Db() + " has reached the file size limit"), std::string::npos)
      << h.reason;
  EXPECT_EQ(h.unrecorded_outcomes, 1);
  v1::SubmitJobRequest req;
  *req.mutable_spec() = Spec(kSucceeds);
  const absl::Status refused = jobs_->Submit(req).status();
  EXPECT_EQ(refused.code(), absl::StatusCode::kResourceExhausted) << refused;
  EXPECT_EQ(jobs_->Delete(gated).code(), absl::StatusCode::kUnavailable);
  // The queued job is not started while its start cannot be recorded.
  EXPECT_EQ(jobs_->Get(queued)->state(), v1::PENDING);
  EXPECT_EQ(executor_.runs(), 1);

  full.Lift();  // room again: the outcome is stored, work resumes
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while (std::chrono::steady_clock::now() < until &&
         (!jobs_->Health().accepting_work || jobs_->Health().unrecorded_outcomes > 0)) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_TRUE(jobs_->Health().accepting_work);
  EXPECT_EQ(jobs_->Health().unrecorded_outcomes, 0);
  EXPECT_EQ(WaitForEnd(queued).state(), v1::SUCCEEDED);
  // In the file, through another connection: nothing lost.
  auto other = JobStore::Open(Db());
  ASSERT_TRUE(other.ok()) << other.status();
  auto row = (*other)->Get(gated);
  ASSERT_TRUE(row.ok() && row->has_value());
  EXPECT_EQ((*row)->state, v1::SUCCEEDED);
  v1::JobResult stored;
  ASSERT_TRUE(stored.ParseFromString(**(*other)->Result(gated)));
  EXPECT_EQ(stored.model(), "ran " + gated);
  EXPECT_EQ(**(*other)->ExportData(gated, "a.csv"), "1,2\n");
  EXPECT_TRUE(jobs_->Get(gated)->progress().detail().empty());
}

// Writes a job record as a server that died while running it leaves it.
void WriteRunning(JobStore& store, const std::string& id, const v1::JobSpec& spec, int attempts) {
  v1::Job job;
  job.set_id(id);
  job.set_name("jobs/" + id);
  job.set_state(v1::PENDING);
  *job.mutable_spec() = spec;
  job.set_model(spec.model());
  JobRow row{id, 0, "", v1::PENDING, spec.model(), 0, job.SerializeAsString()};
  ASSERT_TRUE(store.Insert(&row).ok());
  job.set_state(v1::RUNNING);
  for (int i = 0; i < attempts; ++i) {
    ASSERT_TRUE(store.Update(id, v1::RUNNING, job.SerializeAsString(), JobStore::Attempt::kStarted).ok());
  }
}

TEST_F(JobFaultsTest, AJobFoundRunningAfterTwoStopsIsFailedAndOneAfterOneStopRunsAgain) {
  WriteRunning(*store_, "twice", Spec(kSucceeds), 2);
  WriteRunning(*store_, "once", Spec(kSucceeds), 1);
  StartManager();
  const v1::Job twice = *jobs_->Get("twice");
  EXPECT_EQ(twice.state(), v1::FAILED);
  EXPECT_EQ(twice.error().code(), "INTERNAL");
  EXPECT_NE(twice.error().message().find("the server stopped twice while running this job; not run again"),
            std::string::npos)
      << twice.error().message();
  EXPECT_EQ((**store_->Get("twice")).state, v1::FAILED) << "stored so";
  EXPECT_EQ(WaitForEnd("once").state(), v1::SUCCEEDED);
  EXPECT_EQ(executor_.runs(), 1) << "only the job stopped once ran again";
  // Its run was counted: the start stored its second attempt.
  EXPECT_EQ((**store_->Get("once")).attempts, 2);
}

}  // namespace
}  // namespace gaga
