// Scheduling across jobs and studies, in-process over a real SQLite file with
// a test Executor whose jobs wait at a gate the test opens: study parents hold
// no worker (a child of a second study runs while the first study is open; a
// queued job of higher priority goes before a study's remaining children),
// and a job waiting for another lends its core (a queued job starts on it;
// the waiter takes a core back before any queued job starts).
#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <filesystem>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "google/protobuf/util/json_util.h"
#include "server/jobs/executor.h"
#include "server/jobs/job_manager.h"
#include "server/spec/study.h"
#include "storage/job_store.h"

#include "tests/server/small_job.h"

namespace gaga {
namespace {

constexpr int kLends = 7;  // ga.seed of a job that lends its core while it waits at its gate

// A small job spec; `seed` tells the test executor what to do.
v1::JobSpec Spec(int seed) { return SmallJobSpec(seed); }

v1::JobSpec StudySpec(int repeats) {
  v1::JobSpec spec;
  *spec.mutable_base() = Spec(1);
  spec.set_repeats(static_cast<uint32_t>(repeats));
  return spec;
}

// Every job waits at its own gate until the test opens it (or it is
// cancelled); the executor records which jobs have started, which run now,
// and, for a kLends job, when it took its core back.
class GateExecutor : public Executor {
 public:
  const char* name() const override { return "gate"; }
  bool runs_in_process() const override { return true; }
  absl::StatusOr<JobOutput> Run(const ExecutionRequest& request) override {
    const std::string id = request.job_id;
    const bool lends = request.spec.ga().seed() == kLends;
    {
      std::lock_guard lock(mu_);
      started_.insert(id);
      running_.insert(id);
      order_.push_back("start " + id);
    }
    cv_.notify_all();
    if (lends && request.core) {
      {
        std::lock_guard lock(mu_);
        budget_ = request.core->budget();
      }
      request.core->Lend();
    }
    {
      std::unique_lock lock(mu_);
      // The cancel flag is raised without a notify of cv_: poll it too.
      while (!open_.contains(id) && !*request.cancelled) cv_.wait_for(lock, std::chrono::milliseconds(5));
    }
    if (lends && request.core) {
      (void)request.core->Reclaim([&] { return request.cancelled->load(); });
      std::lock_guard lock(mu_);
      reclaimed_.insert(id);
      order_.push_back("reclaimed " + id);
    }
    {
      std::lock_guard lock(mu_);
      running_.erase(id);
    }
    cv_.notify_all();
    if (*request.cancelled) return absl::CancelledError("cancelled");
    JobOutput out;
    out.result.set_model(absl::StrCat("ran ", id));
    return out;
  }
  void Open(const std::string& id) {
    std::lock_guard lock(mu_);
    open_.insert(id);
    cv_.notify_all();
  }
  // Opens every started job's gate (those that start later end with the shutdown's cancel).
  void OpenAll() {
    std::lock_guard lock(mu_);
    for (const std::string& id : started_) open_.insert(id);
    cv_.notify_all();
  }
  // Waits (at most `seconds`) until `id` runs; false if it did not.
  bool WaitRunning(const std::string& id, double seconds = 20) {
    std::unique_lock lock(mu_);
    return cv_.wait_for(lock, std::chrono::duration<double>(seconds), [&] { return running_.contains(id); });
  }
  // Waits (at most `seconds`) until a lending job waits in Reclaim for its core; false if none did.
  bool WaitResuming(double seconds = 20) {
    const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
    while (std::chrono::steady_clock::now() < until) {
      {
        std::lock_guard lock(mu_);
        if (budget_ && budget_->resuming() > 0) return true;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    return false;
  }
  bool Started(const std::string& id) {
    std::lock_guard lock(mu_);
    return started_.contains(id);
  }
  std::vector<std::string> Order() {
    std::lock_guard lock(mu_);
    return order_;
  }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  std::set<std::string> started_, running_, open_, reclaimed_;
  std::vector<std::string> order_;
  internal::CpuBudget* budget_ = nullptr;  // the lending job's
};

class SchedulingTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() / ("gaga_scheduling_" + std::to_string(::getpid()) + "_" +
                                                     ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
    store_ = *JobStore::Open((dir_ / "gaga.db").string());
  }
  void TearDown() override {
    executor_.OpenAll();
    if (jobs_) jobs_->Shutdown();
    jobs_.reset();
    store_.reset();
    std::filesystem::remove_all(dir_);
  }
  void CreateManager(int workers, int max_queue = 256) {
    JobManagerOptions o;
    o.workers = workers;
    o.max_queue = max_queue;
    o.executor = &executor_;
    auto m = JobManager::Create(store_.get(), nullptr, o);
    ASSERT_TRUE(m.ok()) << m.status();
    jobs_ = *std::move(m);
  }
  std::string Submit(const v1::JobSpec& spec, int priority = 0) {
    v1::SubmitJobRequest req;
    *req.mutable_spec() = spec;
    req.set_priority(priority);
    absl::StatusOr<v1::Job> job = jobs_->Submit(req);
    EXPECT_TRUE(job.ok()) << job.status();
    return job.ok() ? job->id() : "";
  }
  // Polls the job until `done(job)` holds (at most 20 s); the last job seen.
  template <typename Done>
  v1::Job WaitFor(const std::string& id, Done&& done) {
    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(20);
    v1::Job job;
    while (std::chrono::steady_clock::now() < until) {
      absl::StatusOr<v1::Job> j = jobs_->Get(id);
      if (j.ok()) job = *j;
      if (j.ok() && done(job)) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    return job;
  }
  v1::Job WaitForState(const std::string& id, v1::JobState state) {
    return WaitFor(id, [state](const v1::Job& j) { return j.state() == state; });
  }

  std::filesystem::path dir_;
  GateExecutor executor_;
  std::unique_ptr<JobStore> store_;
  std::unique_ptr<JobManager> jobs_;
};

// max_queue bounds what clients submit, not the children a study queues:
// with a bound of 3, a study of 6 repeats (open: it counts) queues 5
// children behind its first and two more jobs are still admitted; the next
// submission is refused, and a slot frees when a submitted job starts.
TEST_F(SchedulingTest, AStudysQueuedChildrenDoNotFillTheQueue) {
  CreateManager(/*workers=*/1, /*max_queue=*/3);
  jobs_->Start();
  const std::string a = Submit(StudySpec(6));
  ASSERT_TRUE(executor_.WaitRunning(StudyChildId(a, 0)));
  const std::string plain1 = Submit(Spec(1), /*priority=*/1);
  const std::string plain2 = Submit(Spec(2), /*priority=*/1);
  EXPECT_FALSE(plain1.empty());
  EXPECT_FALSE(plain2.empty());
  v1::SubmitJobRequest req;
  *req.mutable_spec() = Spec(4);
  req.set_priority(1);
  const absl::StatusOr<v1::Job> refused = jobs_->Submit(req);
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kResourceExhausted) << refused.status();
  executor_.Open(StudyChildId(a, 0));
  ASSERT_TRUE(executor_.WaitRunning(plain1));  // of higher priority than the study's other children
  const absl::StatusOr<v1::Job> admitted = jobs_->Submit(req);
  EXPECT_TRUE(admitted.ok()) << admitted.status();
}

// Two workers: a plain job and study A's first child run; the plain job ends
// and A's second child takes its worker; A's first child ends. The worker it
// ran on must take study B's child, although A is still open (its second
// child runs): a parent that followed its children on a worker of its own
// would leave that worker idle with B queued.
TEST_F(SchedulingTest, AChildOfASecondStudyRunsWhileTheFirstStudyIsOpen) {
  CreateManager(/*workers=*/2);
  const std::string plain = Submit(Spec(1));
  const std::string a = Submit(StudySpec(2));
  jobs_->Start();
  const std::string a0 = StudyChildId(a, 0), a1 = StudyChildId(a, 1);
  ASSERT_TRUE(executor_.WaitRunning(plain));
  ASSERT_TRUE(executor_.WaitRunning(a0));
  EXPECT_FALSE(executor_.Started(a1)) << "two workers, two jobs running: " << a1 << " waits";
  executor_.Open(plain);
  ASSERT_TRUE(executor_.WaitRunning(a1));
  executor_.Open(a0);
  ASSERT_EQ(WaitForState(a0, v1::SUCCEEDED).state(), v1::SUCCEEDED);

  const std::string b = Submit(StudySpec(1));
  const std::string b0 = StudyChildId(b, 0);
  EXPECT_TRUE(executor_.WaitRunning(b0)) << "study B's child never ran while study A was open";
  EXPECT_EQ(jobs_->Get(a)->state(), v1::RUNNING);
  EXPECT_EQ(jobs_->Get(a1)->state(), v1::RUNNING);
  executor_.Open(a1);
  executor_.Open(b0);
  EXPECT_EQ(WaitForState(a, v1::SUCCEEDED).state(), v1::SUCCEEDED);
  EXPECT_EQ(WaitForState(b, v1::SUCCEEDED).state(), v1::SUCCEEDED);
}

// One worker: while study A's first child runs, a job of higher priority is
// submitted; when the child ends, the worker takes that job, not A's second
// child (the queue's order holds across studies and jobs).
TEST_F(SchedulingTest, AQueuedJobOfHigherPriorityGoesBeforeAStudysRemainingChildren) {
  CreateManager(/*workers=*/1);
  jobs_->Start();
  const std::string a = Submit(StudySpec(2));
  const std::string a0 = StudyChildId(a, 0), a1 = StudyChildId(a, 1);
  ASSERT_TRUE(executor_.WaitRunning(a0));
  const std::string urgent = Submit(Spec(1), /*priority=*/5);
  executor_.Open(a0);
  EXPECT_TRUE(executor_.WaitRunning(urgent)) << "the priority-5 job did not run after " << a0;
  EXPECT_FALSE(executor_.Started(a1)) << a1 << " ran before the priority-5 job";
  executor_.Open(urgent);
  ASSERT_TRUE(executor_.WaitRunning(a1));
  executor_.Open(a1);
  EXPECT_EQ(WaitForState(a, v1::SUCCEEDED).state(), v1::SUCCEEDED);
}

// One worker (one core): a job that waits for another lends its core, so a
// queued job starts on it; when the wait ends, the waiter takes the core back
// before the next queued job starts.
TEST_F(SchedulingTest, AWaitingJobLendsItsCoreAndTakesItBackBeforeQueuedJobs) {
  CreateManager(/*workers=*/1);
  jobs_->Start();
  const std::string waiter = Submit(Spec(kLends));
  ASSERT_TRUE(executor_.WaitRunning(waiter));
  const std::string second = Submit(Spec(1));
  EXPECT_TRUE(executor_.WaitRunning(second)) << "the lent core was not used";
  const std::string third = Submit(Spec(1));
  executor_.Open(waiter);  // its Reclaim waits: `second` holds the only core
  // Only once the waiter waits for its core may `second` end: else the
  // worker standing by for `third` takes the core first, as the rule allows.
  ASSERT_TRUE(executor_.WaitResuming()) << "the waiter never asked for its core back";
  executor_.Open(second);
  ASSERT_EQ(WaitForState(waiter, v1::SUCCEEDED).state(), v1::SUCCEEDED);
  ASSERT_TRUE(executor_.WaitRunning(third));
  executor_.Open(third);
  EXPECT_EQ(WaitForState(third, v1::SUCCEEDED).state(), v1::SUCCEEDED);
  const std::vector<std::string> order = executor_.Order();
  auto at = [&](const std::string& line) { return std::find(order.begin(), order.end(), line) - order.begin(); };
  EXPECT_LT(at("reclaimed " + waiter), at("start " + third)) << "a queued job took the core before the waiter";
  EXPECT_EQ(jobs_->Get(second)->state(), v1::SUCCEEDED);
}

}  // namespace
}  // namespace gaga
