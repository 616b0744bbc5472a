// Internal helper: a chunked parallel loop over [0, n) with cooperative
// cancellation, for the stages' hot loops, and the cores a server's jobs may
// lend each other (CpuBudget).
#ifndef GAGA_CORE_PARALLEL_H_
#define GAGA_CORE_PARALLEL_H_

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <exception>
#include <functional>
#include <utility>
#include <type_traits>
#include <mutex>
#include <thread>
#include <vector>

#include "core/explore.h"

namespace gaga::internal {

// The cores of one machine shared by the jobs that run on it (one per job
// manager). A job's thread holds one core while it computes; a job that
// waits for another (for its stage output, say) gives its core back
// (Release) and takes one again when its wait ends (Acquire). A ParallelFor
// called on a thread inside a CpuBudget::Scope borrows the cores nobody holds
// (one helper thread each, beyond its own `threads`) and gives each back
// between two chunks as soon as someone waits in Acquire, so a stage runs on
// every idle core while nothing else needs them. Results do not change: a
// loop's chunks are the same on any number of threads.
//
// Thread safety: every method is thread-safe. Units: cores (threads).
class CpuBudget {
 public:
  // Who waits for a core: a job resuming after a wait goes before a job
  // starting (it holds memory and may hold other jobs up).
  enum class Turn { kStart = 0, kResume = 1 };

  explicit CpuBudget(int cores) : cores_(std::max(1, cores)) {}
  CpuBudget(const CpuBudget&) = delete;
  CpuBudget& operator=(const CpuBudget&) = delete;

  int cores() const { return cores_; }
  // Cores nobody holds now.
  int idle() const { return cores_ - held_.load(std::memory_order_relaxed); }
  // True while someone waits in Acquire (lent cores are then given back).
  bool wanted() const { return waiters() > 0; }
  int waiters() const { return waiting_.load(std::memory_order_relaxed); }
  // Of them, those resuming (Turn::kResume) now.
  int resuming() const {
    std::lock_guard lock(mu_);
    return resuming_;
  }

  // Blocks until the caller holds a core (true), or until give_up() holds
  // (false, holding none); give_up is checked at every wake-up (Interrupt
  // wakes every waiter). A kStart waiter lets every kResume waiter go first.
  bool Acquire(Turn turn, const std::function<bool()>& give_up) {
    std::unique_lock lock(mu_);
    int& mine = turn == Turn::kResume ? resuming_ : starting_;
    ++mine;
    waiting_.fetch_add(1, std::memory_order_relaxed);
    bool got = false;
    while (true) {
      if (give_up && give_up()) break;
      const bool my_turn = turn == Turn::kResume || resuming_ == 0;
      if (my_turn && held_.load(std::memory_order_relaxed) < cores_) {
        held_.fetch_add(1, std::memory_order_relaxed);
        got = true;
        break;
      }
      freed_.wait(lock);
    }
    --mine;
    waiting_.fetch_sub(1, std::memory_order_relaxed);
    if (!got) freed_.notify_all();  // a kStart waiter may go now
    return got;
  }
  // A core nobody holds and nobody waits for, without blocking.
  bool TryAcquire() {
    if (idle() <= 0 || wanted()) return false;
    std::lock_guard lock(mu_);
    if (held_.load(std::memory_order_relaxed) >= cores_ || waiting_.load(std::memory_order_relaxed) > 0) return false;
    held_.fetch_add(1, std::memory_order_relaxed);
    return true;
  }
  void Release() {
    {
      std::lock_guard lock(mu_);
      held_.fetch_sub(1, std::memory_order_relaxed);
    }
    freed_.notify_all();
  }
  // Wakes every Acquire to check its give_up.
  void Interrupt() {
    { std::lock_guard lock(mu_); }
    freed_.notify_all();
  }

  // The budget the calling thread's ParallelFor borrows from (null: none).
  static CpuBudget*& Current() {
    static thread_local CpuBudget* current = nullptr;
    return current;
  }
  // Sets Current() for the calling thread for its lifetime (null: none).
  class Scope {
   public:
    explicit Scope(CpuBudget* b) : previous_(std::exchange(Current(), b)) {}
    ~Scope() { Current() = previous_; }
    Scope(const Scope&) = delete;
    Scope& operator=(const Scope&) = delete;

   private:
    CpuBudget* previous_;
  };

 private:
  const int cores_;
  mutable std::mutex mu_;
  std::condition_variable freed_;
  std::atomic<int> held_{0}, waiting_{0};
  int resuming_ = 0, starting_ = 0;  // waiters by turn, guarded by mu_
};

// Calls fn(begin, end) over chunks of [0, n) on `threads` workers (<= 1: the
// caller's thread), plus, on a thread with a CpuBudget::Current(), one helper
// per idle core of that budget while chunks remain (see CpuBudget). Stops
// handing out chunks once control is cancelled, and then sets *cancelled. fn
// must be safe to call concurrently on disjoint ranges; which thread runs a
// chunk must not change its result.
// An exception thrown by fn (std::bad_alloc, say) stops the other workers
// from taking chunks and is rethrown on the calling thread once all have
// joined; the first one thrown wins. No exception ends the process.
template <typename Fn>
void ParallelFor(int threads, int64_t n, int64_t chunk, const StageControl& control, std::atomic<bool>* cancelled,
                 Fn&& fn) {
  std::atomic<int64_t> next{0};
  std::atomic<bool> failed{false};
  std::mutex error_mu;
  std::exception_ptr error;
  // One chunk: false once none is left (or the loop stops).
  auto one = [&]() -> bool {
    try {
      const int64_t begin = next.fetch_add(chunk);
      if (begin >= n || cancelled->load(std::memory_order_relaxed) || failed.load(std::memory_order_relaxed)) {
        return false;
      }
      if (control.IsCancelled()) {
        *cancelled = true;
        return false;
      }
      fn(begin, std::min(n, begin + chunk));
      return true;
    } catch (...) {
      std::lock_guard lock(error_mu);
      if (!error) error = std::current_exception();
      failed = true;
      return false;
    }
  };
  auto worker = [&]() {
    while (one()) {
    }
  };
  CpuBudget* const budget = CpuBudget::Current();
  std::vector<std::thread> helpers;
  // A lent core's helper gives it back between chunks once someone wants it.
  auto helper = [&]() {
    while (!budget->wanted() && one()) {
    }
    budget->Release();
  };
  auto lend = [&]() {
    while (next.load(std::memory_order_relaxed) + chunk < n && budget->TryAcquire()) {
      try {
        helpers.emplace_back(helper);
      } catch (...) {  // no thread: the core goes back
        budget->Release();
        return;
      }
    }
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(worker);
  if (budget) {
    lend();
    while (one()) lend();
  } else {
    worker();
  }
  for (auto& t : pool) t.join();
  for (auto& t : helpers) t.join();
  if (error) std::rethrow_exception(error);
}

// A fixed set of threads for many short parallel loops (a GA iteration's
// missing lookup tables, say), so no thread is started per loop. Run(n, fn)
// calls fn(i) for every i in [0, n) on the workers and the calling thread and
// returns when all calls have returned. One Run at a time (not reentrant);
// fn must be safe to call concurrently for distinct i. If a call throws, no
// further index is handed out, and Run rethrows the first exception on the
// calling thread once every worker has left the loop.
class WorkerPool {
 public:
  explicit WorkerPool(int threads);  // threads - 1 workers (the caller works too); threads >= 1
  ~WorkerPool();
  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;
  int threads() const { return static_cast<int>(workers_.size()) + 1; }
  template <typename Fn>
  void Run(int64_t n, Fn&& fn) {
    RunErased(n, [](void* f, int64_t i) { (*static_cast<std::remove_reference_t<Fn>*>(f))(i); }, &fn);
  }

 private:
  using Call = void (*)(void* fn, int64_t i);
  void RunErased(int64_t n, Call call, void* fn);
  // Takes indices of a loop until none is left; an exception is kept in
  // error_ and ends the loop for everyone.
  void Work(Call call, void* fn, int64_t n);
  // Returns when done() holds or after kSpin.
  template <typename Done>
  static void SpinUntil(Done&& done);
  std::mutex mu_;
  std::condition_variable start_, done_;
  std::vector<std::thread> workers_;
  // Loops come every few tens of microseconds in a GA: a worker (and the
  // caller, waiting for the workers) first spins this long on gen_ (busy_)
  // before sleeping, which saves a futex wake-up per loop.
  static constexpr std::chrono::microseconds kSpin{50};
  std::atomic<uint64_t> gen_{0};  // generation_, readable without mu_
  // The current loop, guarded by mu_; workers copy it when they wake, and a
  // new loop starts only when no worker is still inside the previous one.
  Call call_ = nullptr;
  void* fn_ = nullptr;
  int64_t n_ = 0;
  std::atomic<int64_t> next_{0};
  uint64_t generation_ = 0;  // bumped per Run
  std::atomic<int> busy_{0}; // workers inside a loop (changed under mu_)
  bool stop_ = false;
  std::exception_ptr error_;  // the loop's first exception, guarded by mu_
};

inline WorkerPool::WorkerPool(int threads) {
  for (int t = 1; t < threads; ++t) {
    workers_.emplace_back([this] {
      uint64_t seen = 0;
      std::unique_lock lock(mu_);
      while (true) {
        if (!stop_ && generation_ == seen) {
          lock.unlock();
          SpinUntil([&] { return gen_.load(std::memory_order_acquire) != seen; });
          lock.lock();
        }
        start_.wait(lock, [&] { return stop_ || generation_ != seen; });
        if (stop_) return;
        seen = generation_;
        const Call call = call_;  // null: that loop has ended already
        void* const fn = fn_;
        const int64_t n = n_;
        ++busy_;
        lock.unlock();
        if (call) Work(call, fn, n);
        lock.lock();
        if (--busy_ == 0) done_.notify_all();
      }
    });
  }
}

inline WorkerPool::~WorkerPool() {
  {
    std::lock_guard lock(mu_);
    stop_ = true;
  }
  start_.notify_all();
  for (std::thread& t : workers_) t.join();
}

template <typename Done>
void WorkerPool::SpinUntil(Done&& done) {
  const auto until = std::chrono::steady_clock::now() + kSpin;
  while (!done()) {
    for (int k = 0; k < 64; ++k) {
#if defined(__x86_64__) || defined(__i386__)
      __builtin_ia32_pause();
#endif
    }
    if (std::chrono::steady_clock::now() > until) return;
  }
}

inline void WorkerPool::Work(Call call, void* fn, int64_t n) {
  try {
    for (int64_t i = next_.fetch_add(1); i < n; i = next_.fetch_add(1)) call(fn, i);
  } catch (...) {
    next_.store(n);  // no further index for anyone
    std::lock_guard lock(mu_);
    if (!error_) error_ = std::current_exception();
  }
}

inline void WorkerPool::RunErased(int64_t n, Call call, void* fn) {
  if (n <= 0) return;
  if (workers_.empty() || n == 1) {
    for (int64_t i = 0; i < n; ++i) call(fn, i);  // an exception leaves directly
    return;
  }
  {
    std::unique_lock lock(mu_);
    done_.wait(lock, [&] { return busy_ == 0; });
    call_ = call;
    fn_ = fn;
    n_ = n;
    next_.store(0);
    ++generation_;
    gen_.store(generation_, std::memory_order_release);
  }
  start_.notify_all();
  Work(call, fn, n);
  SpinUntil([&] { return next_.load(std::memory_order_relaxed) >= n && busy_.load(std::memory_order_acquire) == 0; });
  std::unique_lock lock(mu_);
  done_.wait(lock, [&] { return busy_ == 0; });
  call_ = nullptr;
  fn_ = nullptr;
  if (error_) std::rethrow_exception(std::exchange(error_, nullptr));
}

}  // namespace gaga::internal

#endif  // GAGA_CORE_PARALLEL_H_
