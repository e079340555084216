#include "iso/thread_pool.h"

#include <algorithm>
#include <exception>

namespace iso {
namespace {
// Set while a thread runs tasks of a parallel_for: a nested call then runs serially instead of waiting for
// workers that are busy with the outer loop (which would deadlock).
thread_local bool in_pool_task = false;
// What skip_remaining() acts on: the innermost loop running on this thread, a serial one (its flag) or a share of
// a parallel job (the job's index counter and end).
thread_local bool* serial_skip = nullptr;
thread_local std::atomic<std::size_t>* parallel_next = nullptr;
thread_local std::size_t parallel_end = 0;
thread_local const std::atomic<bool>* cancel_scope = nullptr;
struct TaskScope {
  bool previous;
  TaskScope() : previous(in_pool_task) { in_pool_task = true; }
  ~TaskScope() { in_pool_task = previous; }
};
}  // namespace

CancelScope::CancelScope(const std::atomic<bool>* flag) : previous_(cancel_scope) { cancel_scope = flag; }
CancelScope::~CancelScope() { cancel_scope = previous_; }
const std::atomic<bool>* CancelScope::current() { return cancel_scope; }

ThreadPool::ThreadPool(unsigned threads) {
  if (threads == 0) threads = std::max(1u, std::thread::hardware_concurrency());
  // The caller of parallel_for works too, so start one thread fewer.
  for (unsigned t = 1; t < threads; ++t) workers_.emplace_back([this] { worker_loop(); });
}

ThreadPool::~ThreadPool() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  wake_.notify_all();
  for (auto& w : workers_) w.join();
}

ThreadPool& ThreadPool::global() {
  static ThreadPool pool;
  return pool;
}

void ThreadPool::skip_remaining() {
  if (serial_skip != nullptr) *serial_skip = true;
  else if (parallel_next != nullptr) parallel_next->store(parallel_end, std::memory_order_relaxed);
}

void ThreadPool::run_chunks(const std::function<void(std::size_t)>& fn, std::size_t end, std::size_t grain) {
  TaskScope scope;
  struct SkipScope {
    bool* serial = serial_skip;
    std::atomic<std::size_t>* next = parallel_next;
    std::size_t end = parallel_end;
    ~SkipScope() {
      serial_skip = serial;
      parallel_next = next;
      parallel_end = end;
    }
  } restore;
  serial_skip = nullptr;
  parallel_next = &next_;
  parallel_end = end;
  for (;;) {
    std::size_t i = next_.fetch_add(grain, std::memory_order_relaxed);
    if (i >= end) return;
    std::size_t stop = std::min(end, i + grain);
    try {
      for (; i < stop; ++i) fn(i);
    } catch (...) {
      std::lock_guard<std::mutex> lock(mutex_);
      if (!error_) error_ = std::current_exception();
      next_.store(end);  // let everyone finish early
      return;
    }
  }
}

void ThreadPool::worker_loop() {
  std::size_t seen = 0;
  const std::function<void(std::size_t)>* job = nullptr;
  std::size_t end = 0, grain = 1;
  for (;;) {
    {
      std::unique_lock<std::mutex> lock(mutex_);
      wake_.wait(lock, [&] { return stop_ || generation_ != seen; });
      if (stop_) return;
      seen = generation_;
      // A worker that wakes after the job was finished and cleared must not touch it.
      if (job_ == nullptr) continue;
      job = job_;
      end = job_end_;
      grain = job_grain_;
      ++busy_;
    }
    run_chunks(*job, end, grain);
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (--busy_ == 0) done_.notify_all();
    }
  }
}

void ThreadPool::parallel_for(std::size_t begin, std::size_t end, std::size_t grain,
                              const std::function<void(std::size_t)>& fn) {
  if (begin >= end) return;
  if (in_pool_task || workers_.empty() || end - begin <= grain) {
    bool skip = false;
    bool* const outer = serial_skip;
    serial_skip = &skip;
    struct Restore {
      bool* outer;
      ~Restore() { serial_skip = outer; }
    } restore{outer};
    for (std::size_t i = begin; i < end && !skip; ++i) fn(i);
    return;
  }
  std::lock_guard<std::mutex> submit(submit_mutex_);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    job_ = &fn;
    job_end_ = end;
    job_grain_ = std::max<std::size_t>(1, grain);
    next_.store(begin);
    error_ = nullptr;
    ++generation_;
  }
  wake_.notify_all();
  run_chunks(fn, end, job_grain_);
  std::exception_ptr err;
  {
    std::unique_lock<std::mutex> lock(mutex_);
    done_.wait(lock, [&] { return busy_ == 0; });
    job_ = nullptr;
    err = error_;
    error_ = nullptr;
  }
  if (err) std::rethrow_exception(err);
}

}  // namespace iso
