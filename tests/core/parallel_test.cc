// WorkerPool and ParallelFor (core/parallel.h): every index is visited
// exactly once, loop after loop, on any thread count; a ParallelFor borrows
// the idle cores of its CpuBudget and gives them back when a job wants one.
#include "core/parallel.h"

#include <gtest/gtest.h>

#include <atomic>
#include <condition_variable>
#include <mutex>
#include <chrono>
#include <new>
#include <numeric>
#include <stdexcept>
#include <set>
#include <string>
#include <thread>
#include <vector>

namespace gaga::internal {
namespace {

TEST(WorkerPool, EveryIndexOnceAcrossManyShortLoops) {
  for (int threads : {1, 2, 3}) {
    SCOPED_TRACE(threads);
    WorkerPool pool(threads);
    EXPECT_EQ(pool.threads(), threads);
    std::vector<std::atomic<int>> hits(257);
    for (int loop = 0; loop < 3000; ++loop) {
      const int64_t n = loop % 257;  // includes the empty and the one-index loop
      for (auto& h : hits) h.store(0);
      pool.Run(n, [&](int64_t i) { hits[i].fetch_add(1); });
      int64_t wrong = 0;
      for (int64_t i = 0; i < 257; ++i) wrong += hits[i].load() != (i < n ? 1 : 0);
      ASSERT_EQ(wrong, 0) << "loop " << loop << " n " << n;
    }
  }
}

TEST(WorkerPool, UsesMoreThanOneThreadWhenAsked) {
  WorkerPool pool(2);
  std::mutex mu;
  std::set<std::thread::id> seen;
  std::atomic<int> inside{0};
  // Each call waits (briefly) for another call to be running at once, so a
  // single thread could never see two inside.
  std::atomic<bool> overlapped{false};
  pool.Run(64, [&](int64_t) {
    {
      std::lock_guard lock(mu);
      seen.insert(std::this_thread::get_id());
    }
    inside.fetch_add(1);
    for (int spin = 0; spin < 200000 && !overlapped.load(); ++spin) {
      if (inside.load() > 1) overlapped = true;
    }
    inside.fetch_sub(1);
  });
  EXPECT_TRUE(overlapped.load());
  EXPECT_EQ(seen.size(), 2u);
}

TEST(ParallelFor, CoversTheRangeInChunks) {
  std::atomic<bool> cancelled{false};
  std::vector<std::atomic<int>> hits(1000);
  for (auto& h : hits) h.store(0);
  ParallelFor(3, 1000, 7, StageControl{}, &cancelled, [&](int64_t b, int64_t e) {
    for (int64_t i = b; i < e; ++i) hits[i].fetch_add(1);
  });
  int64_t wrong = 0;
  for (auto& h : hits) wrong += h.load() != 1;
  EXPECT_EQ(wrong, 0);
  EXPECT_FALSE(cancelled.load());
}

// A worker whose call throws must not end the process: the exception comes
// back on the calling thread, and the loop stops handing out work.
TEST(ParallelFor, AnExceptionInAWorkerIsRethrownOnTheCaller) {
  for (int threads : {1, 2, 3}) {
    SCOPED_TRACE(threads);
    std::atomic<bool> cancelled{false};
    std::atomic<int64_t> chunks_after{0};
    std::atomic<bool> thrown{false};
    EXPECT_THROW(ParallelFor(threads, 100000, 10, StageControl{}, &cancelled,
                             [&](int64_t b, int64_t) {
                               if (thrown.load()) {
                                 chunks_after.fetch_add(1);
                                 // A slow chunk, so that a loop that went on after the
                                 // failure would run ~10,000 of them here.
                                 std::this_thread::sleep_for(std::chrono::microseconds(200));
                               }
                               if (b == 50) {
                                 thrown = true;
                                 throw std::bad_alloc();
                               }
                             }),
                 std::bad_alloc);
    // The other workers stop taking chunks once the failure is recorded (the
    // throw itself takes a while, more under AddressSanitizer): far fewer
    // than the 9,995 chunks left.
    EXPECT_LT(chunks_after.load(), 2000);
    EXPECT_FALSE(cancelled.load());
  }
}

TEST(WorkerPool, AnExceptionInACallIsRethrownAndThePoolRunsTheNextLoop) {
  for (int threads : {1, 2, 3}) {
    SCOPED_TRACE(threads);
    WorkerPool pool(threads);
    std::atomic<int64_t> calls{0};
    EXPECT_THROW(pool.Run(100000,
                          [&](int64_t i) {
                            calls.fetch_add(1);
                            if (i == 3) throw std::runtime_error("call 3");
                          }),
                 std::runtime_error);
    EXPECT_LT(calls.load(), 100000);
    std::vector<std::atomic<int>> hits(64);
    for (auto& h : hits) h.store(0);
    pool.Run(64, [&](int64_t i) { hits[i].fetch_add(1); });
    int64_t wrong = 0;
    for (auto& h : hits) wrong += h.load() != 1;
    EXPECT_EQ(wrong, 0);
  }
}

// Waits (at most 20 s) until pred() holds; its last value.
template <typename Pred>
bool Eventually(Pred&& pred) {
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while (!pred() && std::chrono::steady_clock::now() < until) std::this_thread::yield();
  return pred();
}

// One thread asked for, two cores, one of them idle: the loop runs on two
// threads at once (each of the first chunks waits for a second thread inside).
TEST(ParallelFor, BorrowsTheIdleCoresOfItsBudget) {
  CpuBudget budget(2);
  ASSERT_TRUE(budget.Acquire(CpuBudget::Turn::kStart, {}));  // the caller's own core
  CpuBudget::Scope scope(&budget);
  std::mutex mu;
  std::set<std::thread::id> seen;
  std::atomic<int> inside{0};
  std::atomic<bool> overlapped{false};
  std::atomic<bool> cancelled{false};
  std::vector<std::atomic<int>> hits(64);
  for (auto& h : hits) h.store(0);
  ParallelFor(1, 64, 1, StageControl{}, &cancelled, [&](int64_t b, int64_t e) {
    {
      std::lock_guard lock(mu);
      seen.insert(std::this_thread::get_id());
    }
    inside.fetch_add(1);
    if (b < 2) Eventually([&] { return overlapped.load() || inside.load() > 1; });
    if (inside.load() > 1) overlapped = true;
    inside.fetch_sub(1);
    for (int64_t i = b; i < e; ++i) hits[i].fetch_add(1);
  });
  EXPECT_TRUE(overlapped.load());
  EXPECT_EQ(seen.size(), 2u);
  int64_t wrong = 0;
  for (auto& h : hits) wrong += h.load() != 1;
  EXPECT_EQ(wrong, 0);
  EXPECT_EQ(budget.idle(), 1) << "the borrowed core was not given back";
  budget.Release();
}

// Without a budget (or with none idle) the loop stays on its own threads.
TEST(ParallelFor, BorrowsNothingWhenNoCoreIsIdle) {
  CpuBudget budget(1);
  ASSERT_TRUE(budget.Acquire(CpuBudget::Turn::kStart, {}));
  CpuBudget::Scope scope(&budget);
  std::mutex mu;
  std::set<std::thread::id> seen;
  std::atomic<bool> cancelled{false};
  ParallelFor(1, 256, 1, StageControl{}, &cancelled, [&](int64_t, int64_t) {
    std::lock_guard lock(mu);
    seen.insert(std::this_thread::get_id());
  });
  EXPECT_EQ(seen.size(), 1u);
  budget.Release();
}

// A job that wants a core while a loop has borrowed the last idle one gets it
// before the loop ends: the helper gives it back between two chunks.
TEST(ParallelFor, GivesABorrowedCoreBackWhenAJobWantsOne) {
  CpuBudget budget(2);
  ASSERT_TRUE(budget.Acquire(CpuBudget::Turn::kStart, {}));
  CpuBudget::Scope scope(&budget);
  std::atomic<bool> borrowed{false}, taken{false}, asked{false}, cancelled{false};
  const std::thread::id caller = std::this_thread::get_id();
  std::thread job;
  ParallelFor(1, 100000, 1, StageControl{}, &cancelled, [&](int64_t, int64_t) {
    if (std::this_thread::get_id() != caller) {
      borrowed = true;
      // A helper's chunk lasts until the job waits for a core: it can give
      // the core back only between chunks, with most still to come.
      EXPECT_TRUE(Eventually([&] { return budget.wanted() || taken.load(); }));
      return;
    }
    if (!asked.exchange(true)) {
      // A chunk of the caller's waits until a helper runs, lets a job ask
      // for a core, and waits until it has one: only a helper that gives its
      // core back lets the job in while chunks remain.
      EXPECT_TRUE(Eventually([&] { return borrowed.load(); }));
      job = std::thread([&] {
        if (budget.Acquire(CpuBudget::Turn::kResume, {})) taken = true;
      });
      EXPECT_TRUE(Eventually([&] { return taken.load(); })) << "the job got no core while the loop ran";
    }
  });
  job.join();
  EXPECT_TRUE(taken.load());
  EXPECT_EQ(budget.idle(), 0);  // the caller's and the job's
  budget.Release();
  budget.Release();
}

// A job resuming after a wait takes a freed core before a job that starts.
TEST(CpuBudget, AResumingJobGoesBeforeAStartingOne) {
  CpuBudget budget(1);
  ASSERT_TRUE(budget.Acquire(CpuBudget::Turn::kStart, {}));
  std::mutex mu;
  std::vector<std::string> order;
  std::thread starting([&] {
    ASSERT_TRUE(budget.Acquire(CpuBudget::Turn::kStart, {}));
    {
      std::lock_guard lock(mu);
      order.push_back("start");
    }
    budget.Release();
  });
  ASSERT_TRUE(Eventually([&] { return budget.waiters() == 1; }));
  std::thread resuming([&] {
    ASSERT_TRUE(budget.Acquire(CpuBudget::Turn::kResume, {}));
    {
      std::lock_guard lock(mu);
      order.push_back("resume");
    }
    budget.Release();
  });
  ASSERT_TRUE(Eventually([&] { return budget.waiters() == 2; }));  // both inside Acquire
  budget.Release();
  starting.join();
  resuming.join();
  EXPECT_EQ(order, (std::vector<std::string>{"resume", "start"}));
  EXPECT_EQ(budget.idle(), 1);
}

// Acquire gives up when asked (Interrupt wakes it to check).
TEST(CpuBudget, AcquireGivesUpWhenToldTo) {
  CpuBudget budget(1);
  ASSERT_TRUE(budget.Acquire(CpuBudget::Turn::kStart, {}));
  std::atomic<bool> stop{false}, got{true};
  std::thread t([&] { got = budget.Acquire(CpuBudget::Turn::kStart, [&] { return stop.load(); }); });
  ASSERT_TRUE(Eventually([&] { return budget.wanted(); }));
  stop = true;
  budget.Interrupt();
  t.join();
  EXPECT_FALSE(got.load());
  EXPECT_FALSE(budget.wanted());
  EXPECT_EQ(budget.idle(), 0);
  budget.Release();
}

}  // namespace
}  // namespace gaga::internal
