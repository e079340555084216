// The dataset registry: lazy tree builds on a build worker and summary loads on a loader worker, shared futures
// for waiters, failures remembered for a back-off, LRU eviction under the memory budget.
#include "iso/server/dataset_registry.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <stdexcept>

#include "iso/thread_pool.h"
#include "iso/volume_stats.h"
#include "logging.h"

namespace iso::server {
namespace {

std::vector<std::uint64_t> histogram_256(const Volume& v, std::array<float, 2> range) {
  std::vector<std::uint64_t> bins(256, 0);
  const double lo = range[0], span = double(range[1]) - double(range[0]);
  for (float s : v.samples) {
    int b = span > 0 ? static_cast<int>((double(s) - lo) / span * 256.0) : 0;
    bins[static_cast<std::size_t>(std::clamp(b, 0, 255))] += 1;
  }
  return bins;
}

std::string file_name(const std::string& path) {
  const auto slash = path.find_last_of('/');
  return slash == std::string::npos ? path : path.substr(slash + 1);
}

/// The summary of a loaded volume (name, source and the tree fields are the caller's).
DatasetSummary summary_of(const Volume& v) {
  DatasetSummary s;
  s.dims = v.dims;
  s.spacing = v.spacing;
  const auto range = v.value_range();
  s.value_range = {range[0], range[1]};
  s.histogram = histogram_256(v, range);
  s.suggested_isovalue = suggest_isovalue(v);
  s.modality = v.modality;
  s.unit = v.unit;
  s.description = v.description;
  s.orientation = v.orientation;
  s.loaded = true;
  return s;
}

double ms_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

std::string without_path(std::string text, const std::string& path) {
  const std::string name = file_name(path);
  if (path.empty() || name == path) return text;
  for (auto at = text.find(path); at != std::string::npos; at = text.find(path, at + name.size()))
    text.replace(at, path.size(), name);
  // The folder alone too (a DICOM series names files inside it: "/data/ct1/IM0003" → "ct1/IM0003").
  const auto slash = path.find_last_of('/');
  if (slash != std::string::npos && slash > 0) {
    const std::string folder = path.substr(0, slash + 1);
    for (auto at = text.find(folder); at != std::string::npos; at = text.find(folder, at)) text.erase(at, folder.size());
  }
  return text;
}

DatasetRegistry::DatasetRegistry(std::vector<DatasetSpec> datasets, std::size_t memory_budget_bytes,
                                 RegistryOptions options)
    : budget_(memory_budget_bytes), options_(options) {
  for (auto& spec : datasets) {
    Entry e;
    e.summary.name = spec.name;
    e.summary.source = file_name(spec.path);
    e.spec = std::move(spec);
    const std::string name = e.spec.name;
    if (!entries_.emplace(name, std::move(e)).second)
      throw std::invalid_argument("dataset '" + name + "' is given twice");
  }
  builder_.thread = std::thread([this] { worker_loop(builder_); });
  loader_.thread = std::thread([this] { worker_loop(loader_); });
}

DatasetRegistry::~DatasetRegistry() { stop(); }

void DatasetRegistry::stop() {
  {
    std::lock_guard<std::mutex> lock(queue_mutex_);
    stop_ = true;
    builder_.queue.clear();
    loader_.queue.clear();
  }
  cancel_builds_ = true;  // the build in progress throws Cancelled within one plane
  queue_cv_.notify_all();
  idle_cv_.notify_all();
  for (Worker* w : {&builder_, &loader_})
    if (w->thread.joinable()) w->thread.join();
  // Whoever still waits is told nothing (their callbacks would reach a scheduler that is stopping); a future
  // still pending gets the reason.
  std::lock_guard<std::mutex> lock(mutex_);
  for (auto& [name, e] : entries_)
    for (auto& [degree, slot] : e.trees) {
      slot.waiters.clear();
      if (!slot.ready && slot.promise) {
        try {
          slot.promise->set_exception(std::make_exception_ptr(std::runtime_error("the server is shutting down")));
        } catch (const std::future_error&) {  // already satisfied by the cancelled build
        }
        slot.promise.reset();
      }
    }
}

bool DatasetRegistry::contains(const std::string& name) const {
  std::lock_guard<std::mutex> lock(mutex_);
  return entries_.count(name) != 0;
}

bool DatasetRegistry::add(DatasetSpec spec, std::shared_ptr<const Volume> volume) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (entries_.count(spec.name)) return false;
  Entry e;
  e.summary = summary_of(*volume);
  e.summary.name = spec.name;
  e.summary.source = file_name(spec.path);
  e.volume = std::move(volume);
  e.volume_last_use = ++clock_;
  e.spec = std::move(spec);
  const std::string name = e.spec.name;
  entries_.emplace(name, std::move(e));
  log::registry()->info("dataset added: {} {}x{}x{}", name, entries_.at(name).summary.dims[0],
                        entries_.at(name).summary.dims[1], entries_.at(name).summary.dims[2]);
  evict_to_budget(name, 0);
  return true;
}

std::optional<DatasetSummary> DatasetRegistry::summary(const std::string& name) const {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = entries_.find(name);
  if (it == entries_.end()) return std::nullopt;
  return it->second.summary;
}

std::vector<std::string> DatasetRegistry::names() const {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<std::string> out;
  for (const auto& [name, e] : entries_) out.push_back(name);
  return out;
}

void DatasetRegistry::post(Worker& w, std::function<void()> job) {
  {
    std::lock_guard<std::mutex> lock(queue_mutex_);
    if (stop_) return;
    w.queue.push_back(std::move(job));
  }
  queue_cv_.notify_all();
}

void DatasetRegistry::worker_loop(Worker& w) {
  for (;;) {
    std::function<void()> job;
    {
      std::unique_lock<std::mutex> lock(queue_mutex_);
      w.busy = false;
      idle_cv_.notify_all();
      queue_cv_.wait(lock, [&] { return stop_ || !w.queue.empty(); });
      if (stop_) return;
      job = std::move(w.queue.front());
      w.queue.pop_front();
      w.busy = true;
    }
    try {
      job();
    } catch (const std::exception& e) {
      log::registry()->error("worker job failed: {}", e.what());
    }
  }
}

void DatasetRegistry::wait_idle() {
  std::unique_lock<std::mutex> lock(queue_mutex_);
  idle_cv_.wait(lock, [&] {
    return stop_ || (builder_.queue.empty() && !builder_.busy && loader_.queue.empty() && !loader_.busy);
  });
}

TreeFuture DatasetRegistry::tree(const std::string& name, int degree, std::function<void()> on_ready) {
  if (degree < 1 || degree > 3) throw std::invalid_argument("degree must be 1, 2 or 3");
  {
    std::lock_guard<std::mutex> queue(queue_mutex_);
    if (stop_) throw std::runtime_error("the server is shutting down");
  }
  std::unique_lock<std::mutex> lock(mutex_);
  auto it = entries_.find(name);
  if (it == entries_.end()) throw std::out_of_range("unknown dataset '" + name + "'");
  Entry& e = it->second;
  // A failure within its back-off is answered at once, without another build.
  if (auto failed = e.failed_builds.find(degree); failed != e.failed_builds.end()) {
    if (std::chrono::steady_clock::now() < failed->second.until) {
      std::promise<TreePtr> p;
      p.set_exception(failed->second.load ? std::make_exception_ptr(DatasetLoadError(failed->second.error))
                                          : std::make_exception_ptr(std::runtime_error(failed->second.error)));
      lock.unlock();
      if (on_ready) on_ready();
      return p.get_future().share();
    }
    e.failed_builds.erase(failed);
  }
  // A tree evicted while still in use: taken back rather than built twice.
  if (auto ev = e.evicted.find(degree); ev != e.evicted.end() && e.trees.count(degree) == 0) {
    if (TreePtr alive = ev->second.lock()) {
      TreeSlot slot;
      slot.promise = std::make_shared<std::promise<TreePtr>>();
      slot.future = slot.promise->get_future().share();
      slot.promise->set_value(alive);
      slot.ready = true;
      slot.bytes = alive->resident_bytes();
      slot.last_use = ++clock_;
      e.trees.emplace(degree, std::move(slot));
      auto& built = e.summary.degrees_built;
      if (std::find(built.begin(), built.end(), degree) == built.end()) built.push_back(degree);
      std::sort(built.begin(), built.end());
      log::registry()->info("taken back: {} degree {} (evicted, still in use)", name, degree);
    }
    e.evicted.erase(ev);
  }
  auto slot_it = e.trees.find(degree);
  if (slot_it != e.trees.end()) {
    TreeSlot& slot = slot_it->second;
    slot.last_use = ++clock_;
    if (!slot.ready) {
      if (on_ready) slot.waiters.push_back(std::move(on_ready));
      return slot.future;
    }
    TreeFuture f = slot.future;
    lock.unlock();
    if (on_ready) on_ready();
    return f;
  }
  // First use of this degree: one build, every later caller waits on the same future.
  TreeSlot slot;
  slot.promise = std::make_shared<std::promise<TreePtr>>();
  slot.future = slot.promise->get_future().share();
  slot.last_use = ++clock_;
  if (on_ready) slot.waiters.push_back(std::move(on_ready));
  TreeFuture f = slot.future;
  e.trees.emplace(degree, std::move(slot));
  lock.unlock();
  log::registry()->info("build queued: {} degree {}", name, degree);
  post(builder_, [this, name, degree] { build_tree(name, degree); });
  return f;
}

std::shared_ptr<const Volume> DatasetRegistry::ensure_volume(const std::string& name) {
  DatasetSpec spec;
  {
    std::unique_lock<std::mutex> lock(mutex_);
    Entry& e = entries_.at(name);
    e.volume_last_use = ++clock_;
    // The other worker is reading it: wait for that read instead of making a second copy.
    loaded_cv_.wait(lock, [&] { return !e.loading; });
    if (e.volume) return e.volume;
    spec = e.spec;
    e.loading = true;
  }
  struct LoadingDone {
    DatasetRegistry& r;
    const std::string& name;
    ~LoadingDone() {
      {
        std::lock_guard<std::mutex> lock(r.mutex_);
        r.entries_.at(name).loading = false;
      }
      r.loaded_cv_.notify_all();
    }
  } loading_done{*this, name};
  const auto t0 = std::chrono::steady_clock::now();
  log::registry()->info("load start: {} from {}", name, spec.path);
  int last_decile = -1;
  std::shared_ptr<const Volume> vol;
  try {
    LoadOptions load = spec.load;
    load.isolate = true;  // DICOM is parsed in a child process: GDCM's asserts must not end the server
    Volume v = load_volume(spec.path, load, [&](double f) {
      const int decile = static_cast<int>(f * 10);
      if (decile != last_decile) {
        last_decile = decile;
        log::registry()->debug("load progress: {} {}%", name, decile * 10);
      }
    });
    if (spec.downsample > 1) v = downsample_average(v, spec.downsample);
    vol = std::make_shared<const Volume>(std::move(v));
  } catch (const std::bad_alloc&) {
    log::registry()->error("load failed: {}: out of memory", name);
    throw DatasetLoadError("dataset '" + name + "' (" + file_name(spec.path) + ") does not fit in memory");
  } catch (const std::exception& e) {
    // Every reading problem (VolumeError, a filesystem error, a bad option) is the dataset's: the log keeps the
    // full message, the client gets it without the server's folders.
    log::registry()->error("load failed: {}: {}", name, e.what());
    throw DatasetLoadError(without_path(e.what(), spec.path));
  }
  DatasetSummary s = summary_of(*vol);
  for (const auto& w : vol->warnings) log::registry()->warn("load warning: {}: {}", name, without_path(w, spec.path));
  log::registry()->info("load done: {} {}x{}x{} range [{}, {}] in {:.0f} ms", name, s.dims[0], s.dims[1], s.dims[2],
                        s.value_range[0], s.value_range[1], ms_since(t0));
  std::lock_guard<std::mutex> lock(mutex_);
  Entry& e = entries_.at(name);
  e.volume = vol;
  e.failed_load.reset();
  s.name = e.summary.name;
  s.source = e.summary.source;  // loaded, and no error: a later load that works clears an earlier failure
  s.degrees_built = e.summary.degrees_built;
  s.levels = e.summary.levels;
  e.summary = std::move(s);
  evict_to_budget(name, 0);
  return vol;
}

void DatasetRegistry::build_tree(const std::string& name, int degree) {
  std::shared_ptr<std::promise<TreePtr>> promise;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    promise = entries_.at(name).trees.at(degree).promise;
  }
  TreePtr tree;
  std::exception_ptr error;
  std::string error_text;
  bool load_failed = false;
  bool cold = false;
  try {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      cold = !entries_.at(name).volume;
    }
    auto vol = ensure_volume(name);
    BuildOptions opts;
    opts.degree = degree;
    opts.cancel = &cancel_builds_;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      opts.mode = entries_.at(name).spec.mode;
      opts.levels = entries_.at(name).spec.levels;
      opts.cell_ranges = entries_.at(name).spec.cell_ranges;
      opts.coef_bits = entries_.at(name).spec.coef_bits;
    }
    std::string last_stage;
    int last_quarter = -1;
    opts.progress = [&](const std::string& stage, double f) {
      const int quarter = static_cast<int>(f * 4);
      if (stage != last_stage || quarter != last_quarter) {
        last_stage = stage;
        last_quarter = quarter;
        log::registry()->info("build progress: {} degree {} {} {}%", name, degree, stage, quarter * 25);
      }
    };
    const auto t0 = std::chrono::steady_clock::now();
    tree = RenderTree::build(*vol, opts);
    log::registry()->info("build done: {} degree {}: {} levels, {:.1f} MiB in {:.0f} ms", name, degree,
                          tree->level_count(), tree->resident_bytes() / 1048576.0, ms_since(t0));
  } catch (const Cancelled&) {
    log::registry()->info("build cancelled: {} degree {} (shutting down)", name, degree);
    return;  // stop() tells the future and drops the waiters
  } catch (const DatasetLoadError& e) {
    // Logged by ensure_volume; its message is already free of server folders.
    error_text = e.what();
    load_failed = true;
    error = std::make_exception_ptr(DatasetLoadError(error_text));
  } catch (const std::exception& e) {
    // The log keeps the full message; the waiters (clients) get it without the server's directories.
    log::registry()->error("build failed: {} degree {}: {}", name, degree, e.what());
    std::string path;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      path = entries_.at(name).spec.path;
    }
    error_text = without_path(e.what(), path);
    error = std::make_exception_ptr(std::runtime_error(error_text));
  }
  std::vector<std::function<void()>> waiters;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    Entry& e = entries_.at(name);
    TreeSlot& slot = e.trees.at(degree);
    waiters.swap(slot.waiters);
    if (tree) {
      slot.ready = true;
      slot.bytes = tree->resident_bytes();
      promise->set_value(tree);
      auto& built = e.summary.degrees_built;
      if (std::find(built.begin(), built.end(), degree) == built.end()) built.push_back(degree);
      std::sort(built.begin(), built.end());
      e.summary.levels = tree->level_count();
      e.summary.error.clear();
      evict_to_budget(name, degree);
    } else {
      // The error goes to the waiters, and to every request within the back-off; a later one tries again.
      promise->set_exception(error);
      e.summary.error = error_text;
      e.trees.erase(degree);
      e.failed_builds[degree] = Failure{error_text, std::chrono::steady_clock::now() + options_.failure_backoff, load_failed};
    }
  }
  if (options_.on_build) options_.on_build(name, cold, tree != nullptr);
  for (auto& w : waiters) w();
}

std::size_t DatasetRegistry::total_bytes() const {
  std::size_t t = 0;
  for (const auto& [n, b] : bytes_by_dataset_locked()) t += b;
  return t;
}

void DatasetRegistry::evict_to_budget(const std::string& keep_name, int keep_degree) {
  while (total_bytes() > budget_) {
    // The least recently used ready tree or loaded volume, never the one just made.
    std::string victim;
    int victim_degree = 0;  // 0: the volume
    std::uint64_t oldest = UINT64_MAX;
    for (auto& [n, e] : entries_) {
      for (auto& [d, s] : e.trees)
        if (s.ready && !(n == keep_name && d == keep_degree) && s.last_use < oldest) {
          oldest = s.last_use;
          victim = n;
          victim_degree = d;
        }
      if (e.volume && !(n == keep_name && keep_degree == 0) && e.volume_last_use < oldest) {
        oldest = e.volume_last_use;
        victim = n;
        victim_degree = 0;
      }
    }
    if (victim.empty()) {
      log::registry()->warn("memory budget {:.0f} MiB is below what is resident ({:.0f} MiB): the dataset in use, "
                            "and trees evicted that frames in flight still hold",
                            budget_ / 1048576.0, total_bytes() / 1048576.0);
      return;
    }
    Entry& e = entries_.at(victim);
    if (victim_degree == 0) {
      log::registry()->info("evict: {} volume", victim);
      e.volume.reset();  // sessions rendering keep their trees; a later build reloads it
    } else {
      log::registry()->info("evict: {} degree {} tree ({:.1f} MiB)", victim, victim_degree,
                            e.trees.at(victim_degree).bytes / 1048576.0);
      // Frames in flight may still hold it: it is counted while it lives, and taken back if asked for.
      e.evicted[victim_degree] = e.trees.at(victim_degree).future.get();
      e.trees.erase(victim_degree);
      auto& built = e.summary.degrees_built;
      built.erase(std::remove(built.begin(), built.end(), victim_degree), built.end());
    }
  }
}

void DatasetRegistry::describe_async(std::function<void(std::vector<DatasetSummary>)> done) {
  // Those never loaded, and not failed within their back-off: the others' summaries are known (a summary stays
  // when the budget evicts its volume, so nothing is read again for it).
  auto missing = [this] {
    std::vector<std::string> out;
    const auto now = std::chrono::steady_clock::now();
    std::lock_guard<std::mutex> lock(mutex_);
    for (const auto& [name, e] : entries_)
      if (!e.summary.loaded && !(e.failed_load && now < e.failed_load->until)) out.push_back(name);
    return out;
  };
  if (missing().empty()) return done(describe_now());
  post(loader_, [this, missing, done = std::move(done)] {
    for (const auto& name : missing()) {
      try {
        ensure_volume(name);
      } catch (const std::exception& e) {
        std::lock_guard<std::mutex> lock(mutex_);
        Entry& entry = entries_.at(name);
        entry.summary.error = without_path(e.what(), entry.spec.path);  // ensure_volume logged it
        entry.failed_load =
            Failure{entry.summary.error, std::chrono::steady_clock::now() + options_.failure_backoff, true};
      }
    }
    done(describe_now());
  });
}

std::vector<DatasetSummary> DatasetRegistry::describe_now() const {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<DatasetSummary> out;
  for (const auto& [name, e] : entries_) out.push_back(e.summary);
  return out;
}

DatasetSummary DatasetRegistry::describe(const std::string& name) {
  ensure_volume(name);
  std::lock_guard<std::mutex> lock(mutex_);
  return entries_.at(name).summary;
}

std::map<std::string, std::size_t> DatasetRegistry::resident_bytes_by_dataset() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return bytes_by_dataset_locked();
}

std::map<std::string, std::size_t> DatasetRegistry::bytes_by_dataset_locked() const {
  std::map<std::string, std::size_t> out;
  for (const auto& [n, e] : entries_) {
    std::size_t b = e.volume ? e.volume->samples.size() * sizeof(float) : 0;
    for (const auto& [d, s] : e.trees) b += s.bytes;
    // Evicted trees that frames still hold are in memory all the same.
    for (const auto& [d, weak] : e.evicted)
      if (TreePtr alive = weak.lock()) b += alive->resident_bytes();
    out[n] = b;
  }
  return out;
}

std::size_t DatasetRegistry::resident_bytes() const {
  std::size_t t = 0;
  for (const auto& [n, b] : resident_bytes_by_dataset()) t += b;
  return t;
}

}  // namespace iso::server
