#pragma once
/// \file thread_pool.h
/// A small persistent thread pool with a blocking parallel_for: threads are created once and reused, so that
/// frames and builds do not pay thread start-up or first-touch costs over and over.

#include <atomic>
#include <condition_variable>
#include <cstddef>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace iso {

class ThreadPool {
 public:
  /// `threads` = 0 uses std::thread::hardware_concurrency().
  explicit ThreadPool(unsigned threads = 0);
  ~ThreadPool();
  ThreadPool(const ThreadPool&) = delete;
  ThreadPool& operator=(const ThreadPool&) = delete;

  unsigned size() const { return static_cast<unsigned>(workers_.size()) + 1; }

  /// Runs fn(i) for i in [begin, end) on all threads (the caller included), handing out indices in chunks of
  /// `grain`; returns when every call has finished. The first exception thrown by fn is rethrown here.
  /// Calls from several threads are serialised; a call from inside a task runs serially on that thread.
  void parallel_for(std::size_t begin, std::size_t end, std::size_t grain, const std::function<void(std::size_t)>& fn);

  /// The process-wide pool used by builds and the CPU backend.
  static ThreadPool& global();

 private:
  void worker_loop();
  void run_chunks(const std::function<void(std::size_t)>& fn, std::size_t end, std::size_t grain);

  std::vector<std::thread> workers_;
  std::mutex mutex_;
  std::mutex submit_mutex_;
  std::condition_variable wake_;
  std::condition_variable done_;
  const std::function<void(std::size_t)>* job_ = nullptr;
  std::size_t job_end_ = 0, job_grain_ = 1;
  std::atomic<std::size_t> next_{0};
  unsigned busy_ = 0;
  std::size_t generation_ = 0;
  bool stop_ = false;
  std::exception_ptr error_;
};

/// Convenience: ThreadPool::global().parallel_for(...).
inline void parallel_for(std::size_t begin, std::size_t end, std::size_t grain, const std::function<void(std::size_t)>& fn) {
  ThreadPool::global().parallel_for(begin, end, grain, fn);
}

}  // namespace iso
