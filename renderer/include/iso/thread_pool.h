#pragma once
/// \file thread_pool.h
/// A small persistent thread pool with a blocking parallel_for: threads are created once and reused, so that
/// frames and builds do not pay thread start-up or first-touch costs over and over.
///
/// Threading model: one job at a time over the whole pool. A parallel_for hands its indices to every pool thread
/// and the caller, so one frame (or build stage) finishes as fast as the machine allows. Callers on several
/// threads (sessions, a scheduler thread) are served one after another in the order they take submit_mutex_,
/// never interleaved: each waits until the running job has finished, then gets the whole pool. A call from
/// inside a task (a nested parallel_for) runs serially on that task's thread, since the other threads are busy
/// with the outer job and waiting for them would deadlock. Fairness between callers is the caller's business
/// (the service's scheduler), latency per job the pool's. CpuRenderer (cpu_renderer.h) follows the same model.

#include <atomic>
#include <condition_variable>
#include <cstddef>
#include <functional>
#include <mutex>
#include <stdexcept>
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
  /// `grain`; returns when every call has finished. The first exception thrown by fn is rethrown here (indices
  /// not yet handed out are skipped) and the pool stays usable. Calls from several threads are serialised, each
  /// over the whole pool; a call from inside a task, or a range of at most `grain` indices, runs serially on the
  /// calling thread.
  void parallel_for(std::size_t begin, std::size_t end, std::size_t grain, const std::function<void(std::size_t)>& fn);

  /// Called from inside fn: the innermost parallel_for running on this thread hands out no more indices (those
  /// running finish). The CPU backend ends a time slice this way, so the tiles after it cost nothing.
  static void skip_remaining();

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

/// What a stopped job throws (CancelScope).
struct Cancelled : std::runtime_error {
  Cancelled() : std::runtime_error("cancelled") {}
};

/// While one lives on a thread, the free parallel_for below, called from that thread, checks `flag` before each
/// index it runs and throws Cancelled once it is set. The tree build's loops run over planes (or chunks of
/// planes), so a build stops within one plane's work (RenderTree::build with BuildOptions::cancel).
class CancelScope {
 public:
  explicit CancelScope(const std::atomic<bool>* flag);
  ~CancelScope();
  CancelScope(const CancelScope&) = delete;
  CancelScope& operator=(const CancelScope&) = delete;
  /// The innermost scope's flag on this thread, or nullptr.
  static const std::atomic<bool>* current();

 private:
  const std::atomic<bool>* previous_;
};

/// Convenience: ThreadPool::global().parallel_for(...), stoppable through the caller's CancelScope.
inline void parallel_for(std::size_t begin, std::size_t end, std::size_t grain, const std::function<void(std::size_t)>& fn) {
  const std::atomic<bool>* stop = CancelScope::current();
  if (stop == nullptr) return ThreadPool::global().parallel_for(begin, end, grain, fn);
  ThreadPool::global().parallel_for(begin, end, grain, [&](std::size_t i) {
    if (stop->load(std::memory_order_relaxed)) throw Cancelled();
    fn(i);
  });
}

}  // namespace iso
