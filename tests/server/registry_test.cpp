// DatasetRegistry without sockets: shared builds, failed builds that are retried, the LRU memory budget.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <atomic>
#include <condition_variable>
#include <mutex>
#include <future>
#include <thread>
#include <string>
#include <unistd.h>

#include "iso/cpu_renderer.h"
#include "iso/render_tree.h"
#include "iso/server/metrics.h"
#include "iso/server/scheduler.h"
#include "iso/server/dataset_registry.h"
#include "iso/synthetic.h"

namespace iso::server {
namespace {

using namespace std::chrono_literals;

DatasetSpec spec(const std::string& name, const std::string& path) {
  DatasetSpec s;
  s.name = name;
  s.path = path;
  return s;
}

TreePtr get_within(const TreeFuture& f, std::chrono::seconds timeout) {
  if (f.wait_for(timeout) != std::future_status::ready) throw std::runtime_error("tree build did not finish in time");
  return f.get();
}

/// The larger of synth:sphere:32's degree-1 and degree-2 trees: a budget just over it holds one of them.
std::size_t largest_sphere32_tree_bytes() {
  const Volume v = make_synthetic("sphere", 32);
  std::size_t biggest = 0;
  for (int d : {1, 2}) {
    BuildOptions o;
    o.degree = d;
    biggest = std::max(biggest, RenderTree::build(v, o)->resident_bytes());
  }
  return biggest;
}

TEST(Registry, TwoCallsShareOneFutureAndOneBuild) {
  DatasetRegistry reg({spec("s", "synth:sphere:24")}, std::size_t(1) << 30);
  int ready_calls = 0;
  std::mutex m;
  auto count = [&] {
    std::lock_guard<std::mutex> lock(m);
    ++ready_calls;
  };
  TreeFuture a = reg.tree("s", 2, count);
  TreeFuture b = reg.tree("s", 2, count);
  TreePtr ta = get_within(a, 30s), tb = get_within(b, 30s);
  ASSERT_TRUE(ta);
  EXPECT_EQ(ta.get(), tb.get()) << "two callers of the same dataset/degree must share one build";
  reg.wait_idle();
  TreePtr tc = get_within(reg.tree("s", 2, count), 1s);  // ready now: no new build
  EXPECT_EQ(ta.get(), tc.get());
  EXPECT_EQ(ready_calls, 3) << "each waiter is told once";
  EXPECT_EQ(ta->degree(), 2);
  auto d = reg.describe_now();
  ASSERT_EQ(d.size(), 1u);
  EXPECT_EQ(d[0].degrees_built, (std::vector<int>{2}));
  EXPECT_THROW(reg.tree("nope", 2), std::out_of_range);
}

TEST(Registry, AFailedBuildIsAnErrorInTheFutureAndALaterCallRetries) {
  char tmpl[] = "/tmp/isowave-reg-XXXXXX";
  ASSERT_NE(mkdtemp(tmpl), nullptr);
  const std::string dir = tmpl;
  const std::string path = dir + "/cube_8x8x8_uint8.raw";  // dims and type from the name; no file yet
  RegistryOptions no_backoff;
  no_backoff.failure_backoff = std::chrono::milliseconds(0);
  DatasetRegistry reg({spec("cube", path)}, std::size_t(1) << 30, no_backoff);
  TreeFuture bad = reg.tree("cube", 1);
  ASSERT_EQ(bad.wait_for(30s), std::future_status::ready);
  try {
    bad.get();
    ADD_FAILURE() << "a missing file must fail the build";
  } catch (const std::exception& e) {
    // Clients get the file's name, never the server's directories.
    const std::string what = e.what();
    EXPECT_NE(what.find("cube_8x8x8_uint8.raw"), std::string::npos) << what;
    EXPECT_EQ(what.find(dir), std::string::npos) << what;
  }
  reg.wait_idle();
  const std::string why = reg.describe_now()[0].error;
  EXPECT_FALSE(why.empty()) << "the summary should say why the dataset failed";
  EXPECT_EQ(why.find(dir), std::string::npos) << why;
  // The file appears: the next call must build again instead of returning the cached failure.
  {
    std::ofstream out(path, std::ios::binary);
    for (int i = 0; i < 512; ++i) out.put(static_cast<char>(i % 200));
  }
  TreeFuture good = reg.tree("cube", 1);
  ASSERT_EQ(good.wait_for(30s), std::future_status::ready);
  TreePtr t;
  EXPECT_NO_THROW(t = good.get());
  ASSERT_TRUE(t);
  EXPECT_EQ(t->degree(), 1);
  reg.wait_idle();
  EXPECT_TRUE(reg.describe_now()[0].error.empty()) << "a build that works clears the earlier failure";
  std::filesystem::remove_all(dir);
}

TEST(Registry, MemoryBudgetEvictsTheLeastRecentlyUsedTree) {
  // Measure the trees this registry will build, then give it a budget just over the larger one.
  const std::size_t biggest = largest_sphere32_tree_bytes();
  DatasetRegistry reg({spec("s", "synth:sphere:32")}, biggest + 4096);
  TreePtr t1 = get_within(reg.tree("s", 1), 30s);
  reg.wait_idle();
  EXPECT_EQ(reg.describe_now()[0].degrees_built, (std::vector<int>{1}));
  EXPECT_EQ(t1->degree(), 1);
  t1.reset();  // nobody renders with it any more
  TreePtr t2 = get_within(reg.tree("s", 2), 30s);
  reg.wait_idle();
  EXPECT_EQ(reg.describe_now()[0].degrees_built, (std::vector<int>{2})) << "degree 1 should have been evicted";
  EXPECT_LE(reg.resident_bytes(), reg.memory_budget());
  // Asking again builds it anew.
  TreePtr t1b = get_within(reg.tree("s", 1), 30s);
  EXPECT_EQ(t1b->degree(), 1);
}

// Eviction while a session holds its tree: a session's last frame keeps its tree only weakly (for picks), so once
// the session renders another degree, resident memory is back within the budget.
TEST(Registry, ASessionsLastFrameDoesNotKeepAnEvictedTreeResident) {
  const std::size_t biggest = largest_sphere32_tree_bytes();
  DatasetRegistry reg({spec("s", "synth:sphere:32")}, biggest + 4096);
  CpuRenderer cpu;
  Metrics metrics;
  RenderScheduler sched(cpu, metrics, SchedulerOptions{});
  std::mutex m;
  std::condition_variable cv;
  int frames = 0;
  const auto session = sched.open_session([&](RenderOutcome&& out) {
    EXPECT_TRUE(out.ok) << out.message;
    std::lock_guard<std::mutex> lock(m);
    ++frames;
    cv.notify_all();
  });
  auto render = [&](int degree) {
    RenderJob job;
    job.request.dataset = "s";
    job.request.degree = degree;
    job.request.quality = proto::Quality::still;
    job.request.frame.camera.eye = {60, -40, 30};
    job.request.frame.camera.target = {15.5, 15.5, 15.5};
    job.request.frame.camera.width = 64;
    job.request.frame.camera.height = 48;
    job.request.frame.isos = {IsoSurface{100.0}};
    job.tree = reg.tree("s", degree);
    get_within(job.tree, 30s);
    std::unique_lock<std::mutex> lock(m);
    const int before = frames;
    lock.unlock();
    sched.submit(session, std::move(job));
    lock.lock();
    ASSERT_TRUE(cv.wait_for(lock, 10s, [&] { return frames > before; }));
  };
  render(1);
  render(2);  // evicts degree 1, which the session's last frame was rendered with
  reg.wait_idle();
  std::this_thread::sleep_for(50ms);  // the encoder has let go of the frame it delivered
  EXPECT_LE(reg.resident_bytes(), reg.memory_budget()) << "an evicted tree is still held by the session";
  auto last = sched.last_rendered(session);
  ASSERT_TRUE(last);
  EXPECT_FALSE(last->tree.valid()) << "the last frame holds its tree weakly";
  EXPECT_FALSE(last->rendered_tree.expired()) << "degree 2's tree is the registry's and alive";
  sched.stop();
}

// The CPU renderer with a hook that runs inside render(), while the frame is on the device.
class HookedBackend : public Backend {
 public:
  std::function<void(const TreePtr&, const FrameRequest&)> during;
  FrameStats render(const std::shared_ptr<const RenderTree>& tree, const FrameRequest& request, Frame& out,
                    const RenderControl& control) override {
    if (during) during(tree, request);
    return cpu_.render(tree, request, out, control);
  }
  std::string name() const override { return "hooked"; }
  std::string device() const override { return "cpu, hooked"; }
  std::size_t resident_bytes() const override { return cpu_.resident_bytes(); }

 private:
  CpuRenderer cpu_;
};

// A frame naming a second dataset renders with its tree (FrameRequest::second_tree), holds it while it renders so
// that both trees count as resident even when the budget has evicted one, and afterwards keeps it only weakly.
TEST(Registry, AFramesSecondTreeIsHeldWhileItRendersAndOnlyWeaklyAfter) {
  const std::size_t biggest = largest_sphere32_tree_bytes();
  // Room for one tree: building the second evicts the first, which the job still holds.
  DatasetRegistry reg({spec("s", "synth:sphere:32"), spec("r", "synth:ramp:32")}, biggest + 4096);
  HookedBackend backend;
  Metrics metrics;
  RenderScheduler sched(backend, metrics, SchedulerOptions{});
  std::promise<RenderOutcome> delivered;
  const auto session = sched.open_session([&](RenderOutcome&& out) { delivered.set_value(std::move(out)); });
  RenderJob job;
  job.request.dataset = "s";
  job.request.second_dataset = "r";
  job.request.degree = 1;
  job.request.quality = proto::Quality::still;
  job.request.frame.camera.eye = {60, -40, 30};
  job.request.frame.camera.target = {15.5, 15.5, 15.5};
  job.request.frame.camera.width = 64;
  job.request.frame.camera.height = 48;
  job.request.frame.isos = {IsoSurface{100.0}};
  job.request.frame.color.by = ColorBy::second_dataset;
  job.tree = reg.tree("s", 1);
  get_within(job.tree, 30s);
  job.second_tree = reg.tree("r", 1);
  const std::weak_ptr<const RenderTree> second = get_within(job.second_tree, 30s);
  reg.wait_idle();
  const RenderTree* seen = nullptr;
  bool both_counted = false;
  backend.during = [&](const TreePtr& tree, const FrameRequest& r) {
    seen = r.second_tree.get();
    if (r.second_tree) both_counted = reg.resident_bytes() >= tree->resident_bytes() + r.second_tree->resident_bytes();
  };
  sched.submit(session, std::move(job));
  auto answer = delivered.get_future();
  ASSERT_EQ(answer.wait_for(10s), std::future_status::ready);
  const RenderOutcome out = answer.get();
  ASSERT_TRUE(out.ok) << out.message;
  ASSERT_NE(seen, nullptr) << "the frame was rendered without its second tree";
  EXPECT_EQ(seen, second.lock().get()) << "the registry's tree of r";
  EXPECT_TRUE(both_counted) << "while the frame renders, both its trees are resident and counted";
  ASSERT_TRUE(out.header.legend.has_value());
  EXPECT_EQ(out.header.legend->by, ColorBy::second_dataset);
  {  // held only for this check: the frame's own hold on it is what the rest of the test watches
    const auto second_tree = second.lock();
    ASSERT_NE(second_tree, nullptr);
    EXPECT_EQ(out.header.legend->hi, second_tree->value_range()[1]);  // the ramp's range, not the sphere's
  }
  std::this_thread::sleep_for(50ms);  // the encoder has let go of the frame it delivered
  auto last = sched.last_rendered(session);
  ASSERT_TRUE(last);
  EXPECT_FALSE(last->second_tree.valid()) << "the last frame holds its second tree weakly";
  EXPECT_FALSE(last->request.frame.second_tree);
  EXPECT_EQ(last->rendered_second_tree.lock().get(), seen) << "for a pick, while it lives";
  // Another tree evicts both; nothing of the last frame keeps them resident.
  get_within(reg.tree("s", 2), 30s);
  reg.wait_idle();
  EXPECT_TRUE(second.expired()) << "an evicted second tree is still held by the session";
  EXPECT_LE(reg.resident_bytes(), reg.memory_budget());
  sched.stop();
}

// A tree evicted while a frame still holds it is resident all the same: it is counted, and asking for it again
// takes it back instead of building a second copy.
TEST(Registry, AnEvictedTreeStillInUseIsCountedAndTakenBack) {
  const std::size_t biggest = largest_sphere32_tree_bytes();
  DatasetRegistry reg({spec("s", "synth:sphere:32")}, biggest + 4096);
  TreePtr held = get_within(reg.tree("s", 1), 30s);
  TreePtr t2 = get_within(reg.tree("s", 2), 30s);
  reg.wait_idle();
  EXPECT_EQ(reg.describe_now()[0].degrees_built, (std::vector<int>{2}));
  EXPECT_GE(reg.resident_bytes(), held->resident_bytes() + t2->resident_bytes())
      << "the evicted tree is still in memory and must be counted";
  TreePtr again = get_within(reg.tree("s", 1), 1s);
  EXPECT_EQ(again.get(), held.get()) << "taken back, not built a second time";
}

TEST(Registry, AFailedBuildIsAnsweredFromItsBackOffWithoutAnotherBuild) {
  char tmpl[] = "/tmp/isowave-reg-XXXXXX";
  ASSERT_NE(mkdtemp(tmpl), nullptr);
  const std::string dir = tmpl;
  const std::string path = dir + "/cube_8x8x8_uint8.raw";  // no file
  DatasetRegistry reg({spec("cube", path)}, std::size_t(1) << 30);  // the default back-off: 30 s
  TreeFuture bad = reg.tree("cube", 1);
  ASSERT_EQ(bad.wait_for(30s), std::future_status::ready);
  EXPECT_THROW(bad.get(), std::exception);
  reg.wait_idle();
  {
    std::ofstream out(path, std::ios::binary);  // the file appears, but within the back-off nothing is retried
    for (int i = 0; i < 512; ++i) out.put(static_cast<char>(i % 200));
  }
  bool told = false;
  TreeFuture again = reg.tree("cube", 1, [&] { told = true; });
  EXPECT_TRUE(told) << "a failure in its back-off is answered at once";
  ASSERT_EQ(again.wait_for(0s), std::future_status::ready) << "no build was queued";
  try {
    again.get();
    ADD_FAILURE() << "the remembered failure should have been answered";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("cube_8x8x8_uint8.raw"), std::string::npos) << e.what();
  }
  std::filesystem::remove_all(dir);
}

// `datasets` (describe_async) never waits for a build: the loader is a worker of its own, and a volume evicted
// after it was described is not read again.
TEST(Registry, DescribeDoesNotWaitForABuildNorReloadEvictedVolumes) {
  DatasetRegistry reg({spec("big", "synth:sphere:160"), spec("small", "synth:sphere:16")}, std::size_t(1) << 30);
  std::promise<std::vector<DatasetSummary>> first;
  reg.describe_async([&](std::vector<DatasetSummary> all) { first.set_value(std::move(all)); });
  ASSERT_EQ(first.get_future().wait_for(30s), std::future_status::ready);
  TreeFuture building = reg.tree("big", 3);  // about a second of work on the build worker
  const auto t0 = std::chrono::steady_clock::now();
  std::promise<std::vector<DatasetSummary>> second;
  reg.describe_async([&](std::vector<DatasetSummary> all) { second.set_value(std::move(all)); });
  auto f = second.get_future();
  ASSERT_EQ(f.wait_for(30s), std::future_status::ready);
  const double waited_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_LT(waited_ms, 50) << "datasets waited behind the build";
  EXPECT_EQ(building.wait_for(0s), std::future_status::timeout) << "the build should still be running";
  for (const auto& s : f.get()) EXPECT_TRUE(s.loaded) << s.name;
  get_within(building, 60s);
}

// stop() cancels the build in progress within one plane and drops its waiters; later requests are refused.
TEST(Registry, StopCancelsTheBuildInProgressAndDropsItsWaiters) {
  DatasetRegistry reg({spec("big", "synth:sphere:192")}, std::size_t(1) << 30);
  std::atomic<int> told{0};
  TreeFuture f = reg.tree("big", 3, [&] { ++told; });
  // Loaded (a volume read is not cancellable, and takes long under the sanitizers), then building.
  const auto loading_deadline = std::chrono::steady_clock::now() + 60s;
  while (!reg.describe_now()[0].loaded && std::chrono::steady_clock::now() < loading_deadline)
    std::this_thread::sleep_for(5ms);
  ASSERT_TRUE(reg.describe_now()[0].loaded);
  std::this_thread::sleep_for(30ms);
  const auto t0 = std::chrono::steady_clock::now();
  reg.stop();
  const double stop_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_LT(stop_ms, 200) << "stop() waited for the build to end";
  EXPECT_EQ(told.load(), 0) << "a waiter was called after stop";
  ASSERT_EQ(f.wait_for(0s), std::future_status::ready);
  EXPECT_THROW(f.get(), std::exception);
  EXPECT_THROW(reg.tree("big", 3), std::runtime_error);
}

}  // namespace
}  // namespace iso::server
