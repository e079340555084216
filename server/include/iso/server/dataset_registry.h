#pragma once
/// \file dataset_registry.h
/// The datasets a server knows, their volumes and their render trees. A tree is built on first use per degree
/// ("model only what a scene needs"), logged with progress, cached and shared by every session; two sessions
/// asking for a tree being built wait for the same build. A memory budget evicts the least recently used trees
/// and volumes. Building happens on the registry's build worker, loading a volume only for its summary (the
/// `datasets` answer) on a second worker, never on a caller's thread: a new page's `datasets` does not wait for a
/// build. A failed build or load is remembered with its error for `failure_backoff`, so a broken dataset is not
/// rebuilt on every request. A tree evicted while someone still renders with it stays counted as resident, and a
/// request for it takes it back instead of building a second copy. stop() cancels the build in progress (within
/// one plane) and drops the waiters: the server's shutdown calls it before it stops the scheduler they call.

#include <array>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <future>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "iso/render_tree.h"
#include "iso/server/config.h"
#include "iso/volume.h"

namespace iso::server {

using TreePtr = std::shared_ptr<const RenderTree>;
using TreeFuture = std::shared_future<TreePtr>;

/// What a client sees of a dataset (proto's DatasetInfo is filled from it).
struct DatasetSummary {
  std::string name, source;
  bool loaded = false;               ///< the volume has been read (dims etc. are valid)
  std::string error;                 ///< why loading failed, if it did
  std::array<int, 3> dims{};
  std::array<double, 3> spacing{};
  std::array<double, 2> value_range{};
  std::vector<std::uint64_t> histogram;
  double suggested_isovalue = 0;
  std::vector<int> degrees_built;
  int levels = 0;
  // What the volume says about itself (volume.h): never patient-identifying attributes, the loader reads none.
  std::string modality, unit, description;
  std::optional<PatientOrientation> orientation;
};

/// A dataset whose volume cannot be read (a missing or unreadable file, an unknown format, a malformed file or
/// DICOM series, not enough memory for it): the message names the file (never its folder) and the problem. The
/// clients' fault or the operator's, not the server's: answered as `bad_request`, not `internal`.
class DatasetLoadError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// `text` with every mention of the server-side `path` (and of its folder) reduced to the file name: errors go
/// to clients, which must not learn where the server keeps its data.
std::string without_path(std::string text, const std::string& path);

struct RegistryOptions {
  /// How long a failed build or load is answered with its error before it is tried again.
  std::chrono::milliseconds failure_backoff{30000};
  /// Called once per tree build that ended (not one cancelled at shutdown), on the build worker: its dataset, whether
  /// it had to read the volume from disk first (cold: the volume was not resident), and whether it worked.
  std::function<void(const std::string& dataset, bool cold, bool ok)> on_build;
};

class DatasetRegistry {
 public:
  DatasetRegistry(std::vector<DatasetSpec> datasets, std::size_t memory_budget_bytes, RegistryOptions options = {});
  ~DatasetRegistry();
  DatasetRegistry(const DatasetRegistry&) = delete;
  DatasetRegistry& operator=(const DatasetRegistry&) = delete;

  bool contains(const std::string& name) const;
  /// Registers a dataset at run time (an upload) whose volume is already loaded: its summary is known at once.
  /// False (nothing changed) when the name is taken.
  bool add(DatasetSpec spec, std::shared_ptr<const Volume> volume);
  /// One dataset's summary as known now; nullopt for an unknown name.
  std::optional<DatasetSummary> summary(const std::string& name) const;
  std::vector<std::string> names() const;

  /// The tree of `name` at `degree`; starts loading/building it when needed. `on_ready` runs on the worker
  /// thread once the future is ready (at once when it already is, or holds a failure still in its back-off).
  /// Throws std::out_of_range for an unknown name, std::runtime_error once stopped.
  TreeFuture tree(const std::string& name, int degree, std::function<void()> on_ready = {});

  /// Every summary: at once (on the caller's thread) when each dataset was loaded once or failed within its
  /// back-off; else after the loader worker has loaded the others (volumes evicted since are not reloaded).
  void describe_async(std::function<void(std::vector<DatasetSummary>)> done);
  /// The summaries as known now, without loading anything.
  std::vector<DatasetSummary> describe_now() const;
  /// One dataset's summary, loading it if needed (blocks the caller: worker threads and tests only).
  DatasetSummary describe(const std::string& name);

  /// Bytes held: trees and volumes, per dataset (for /metrics) and in total.
  std::map<std::string, std::size_t> resident_bytes_by_dataset() const;
  std::size_t resident_bytes() const;
  std::size_t memory_budget() const { return budget_; }

  /// Blocks until the workers have finished everything queued so far (tests, start-up preloads).
  void wait_idle();
  /// Cancels the build in progress, drops what is queued and every waiter (never called), joins the workers.
  /// Idempotent; later calls of tree() throw.
  void stop();

 private:
  struct TreeSlot {
    std::shared_ptr<std::promise<TreePtr>> promise;
    TreeFuture future;
    std::vector<std::function<void()>> waiters;
    std::size_t bytes = 0;
    std::uint64_t last_use = 0;
    bool ready = false;
  };
  struct Failure {
    std::string error;
    std::chrono::steady_clock::time_point until;
    bool load = false;  ///< the volume could not be read (DatasetLoadError), not the tree built
  };
  struct Entry {
    DatasetSpec spec;
    std::shared_ptr<const Volume> volume;
    bool loading = false;  ///< a worker is reading the volume (the other waits for it: one read, not two)
    DatasetSummary summary;
    std::map<int, TreeSlot> trees;  ///< by degree
    /// Trees evicted while someone still held them: counted as resident while they live, taken back when asked
    /// for again.
    std::map<int, std::weak_ptr<const RenderTree>> evicted;
    std::map<int, Failure> failed_builds;  ///< by degree, within their back-off
    std::optional<Failure> failed_load;
    std::uint64_t volume_last_use = 0;
  };
  /// One worker thread and its queue.
  struct Worker {
    std::deque<std::function<void()>> queue;
    bool busy = false;
    std::thread thread;
  };

  void post(Worker& w, std::function<void()> job);
  void worker_loop(Worker& w);
  std::size_t total_bytes() const;  ///< mutex_ held
  std::map<std::string, std::size_t> bytes_by_dataset_locked() const;  ///< mutex_ held
  /// Loads `e`'s volume if needed (worker thread; mutex_ not held). Returns it or throws.
  std::shared_ptr<const Volume> ensure_volume(const std::string& name);
  void build_tree(const std::string& name, int degree);
  void evict_to_budget(const std::string& keep_name, int keep_degree);  ///< mutex_ held

  std::size_t budget_;
  RegistryOptions options_;
  mutable std::mutex mutex_;
  std::condition_variable loaded_cv_;  ///< a volume read ended (Entry::loading)
  std::map<std::string, Entry> entries_;
  std::uint64_t clock_ = 0;
  std::atomic<bool> cancel_builds_{false};

  std::mutex queue_mutex_;
  std::condition_variable queue_cv_;
  std::condition_variable idle_cv_;
  bool stop_ = false;
  Worker builder_, loader_;
};

}  // namespace iso::server
