// Live tests: a real `isowave serve` on an ephemeral 127.0.0.1 port (ServerProcess, stopped in every test's
// teardown), real WebSocket and HTTP clients (test_client.h). Frames are checked byte by byte: the 4-byte LE
// length, the JSON header, a JPEG decoded with TurboJPEG.
#include <gtest/gtest.h>
#include <turbojpeg.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <span>
#include <thread>

#include "iso/cpu_renderer.h"
#include "iso/render_tree.h"
#include "iso/synthetic.h"
#include "test_client.h"

namespace isotest {
namespace {

using json = nlohmann::json;
using Clock = std::chrono::steady_clock;

// The sphere dataset: synth:sphere:48, q = |x − c|², c = 23.5 in every axis (voxels = world units).
constexpr double kC = 23.5;
constexpr double kRadius = 15.0;
constexpr double kIso = kRadius * kRadius;
const std::array<double, 3> kEye{kC + 70, kC - 50, kC + 40};

json camera() {
  return {{"eye", {kEye[0], kEye[1], kEye[2]}}, {"target", {kC, kC, kC}}, {"up", {0, 0, 1}}, {"fovy", 40}};
}

json render_request(std::int64_t id, int w, int h, const std::string& quality = "still") {
  return {{"type", "render"},  {"id", id},           {"dataset", "sphere"},
          {"camera", camera()}, {"width", w},        {"height", h},
          {"quality", quality}, {"jpeg_quality", 95}, {"level", 0},
          {"degree", 3},        {"iso", json::array({{{"value", kIso}, {"color", {0.9, 0.9, 0.9}}, {"opacity", 1.0}}})}};
}

struct DecodedFrame {
  json header;
  std::string jpeg;
};

/// Splits a binary frame message: 4-byte little-endian length, that many bytes of JSON, the JPEG.
DecodedFrame split_frame(const std::string& m) {
  if (m.size() < 4) throw std::runtime_error("frame shorter than its length prefix");
  const std::uint32_t n = std::uint8_t(m[0]) | (std::uint32_t(std::uint8_t(m[1])) << 8) |
                          (std::uint32_t(std::uint8_t(m[2])) << 16) | (std::uint32_t(std::uint8_t(m[3])) << 24);
  if (4 + std::size_t(n) > m.size()) throw std::runtime_error("frame header length beyond the message");
  DecodedFrame f;
  f.header = json::parse(m.substr(4, n));
  f.jpeg = m.substr(4 + n);
  return f;
}

struct Image {
  int width = 0, height = 0;
  std::vector<std::uint8_t> rgb;
};

Image decode_jpeg(const std::string& jpeg) {
  tjhandle h = tjInitDecompress();
  if (!h) throw std::runtime_error("tjInitDecompress failed");
  Image img;
  int subsamp = 0, colorspace = 0;
  auto* data = reinterpret_cast<const unsigned char*>(jpeg.data());
  if (tjDecompressHeader3(h, data, jpeg.size(), &img.width, &img.height, &subsamp, &colorspace) != 0) {
    std::string err = tjGetErrorStr2(h);
    tjDestroy(h);
    throw std::runtime_error("not a JPEG: " + err);
  }
  img.rgb.resize(std::size_t(img.width) * img.height * 3);
  if (tjDecompress2(h, data, jpeg.size(), img.rgb.data(), img.width, 0, img.height, TJPF_RGB, TJFLAG_ACCURATEDCT) != 0) {
    std::string err = tjGetErrorStr2(h);
    tjDestroy(h);
    throw std::runtime_error("JPEG decode failed: " + err);
  }
  tjDestroy(h);
  return img;
}

/// The next binary frame (text messages other than hello fail the test by being returned as errors).
std::optional<DecodedFrame> next_frame(WsClient& c, std::chrono::milliseconds timeout, std::string* text_seen = nullptr) {
  const auto deadline = Clock::now() + timeout;
  while (Clock::now() < deadline) {
    auto m = c.read(std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now()));
    if (!m) return std::nullopt;
    if (m->binary) return split_frame(m->data);
    if (m->data.find("\"type\":\"hello\"") != std::string::npos) continue;
    if (text_seen) *text_seen += m->data + "\n";
  }
  return std::nullopt;
}

class Live : public ::testing::Test {
 protected:
  void start(std::vector<std::string> args) { server_ = std::make_unique<ServerProcess>(args); }
  void start_sphere(std::vector<std::string> extra = {}) {
    std::vector<std::string> args = {"--dataset", "sphere=synth:sphere:48,preload=3"};
    args.insert(args.end(), extra.begin(), extra.end());
    start(args);
  }
  void TearDown() override {
    if (server_ && HasFailure()) {
      std::string log = server_->log();
      if (log.size() > 6000) log = "...\n" + log.substr(log.size() - 6000);
      std::cerr << "---- server log ----\n" << log << "--------------------\n";
    }
    server_.reset();  // SIGTERM, up to 3 s, SIGKILL
  }
  int port() const { return server_->port(); }
  /// GET /api/health until it is 200 (the start-up preloads are built) or `limit` passes; the last answer.
  HttpResult wait_ready(std::chrono::seconds limit = std::chrono::seconds(60)) {
    const auto until = std::chrono::steady_clock::now() + limit;
    HttpResult h = http_request(port(), "GET", "/api/health");
    while (h.status == 503 && std::chrono::steady_clock::now() < until) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
      h = http_request(port(), "GET", "/api/health");
    }
    return h;
  }
  std::unique_ptr<ServerProcess> server_;
};

double psnr(std::span<const std::uint8_t> a, std::span<const std::uint8_t> b) {
  double se = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    const double d = double(a[i]) - double(b[i]);
    se += d * d;
  }
  const double mse = se / double(a.size());
  return mse == 0 ? 99.0 : 10.0 * std::log10(255.0 * 255.0 / mse);
}

TEST_F(Live, RoundTripStillFrameMatchesTheInProcessRenderer) {
  start_sphere();
  WsClient c(port(), "/ws?dataset=sphere");
  auto hello = c.read_text_of_type("hello", 10s);
  ASSERT_TRUE(hello) << "no hello on connect";
  EXPECT_EQ(json::parse(*hello)["protocol"], 1);
  c.send_text(R"({"type":"hello","id":1,"client":"gtest"})");
  auto hello2 = c.read_text_of_type("hello", 10s);
  ASSERT_TRUE(hello2);
  EXPECT_EQ(json::parse(*hello2)["id"], 1);

  c.send_text(render_request(2, 256, 192).dump());
  std::string texts;
  auto f = next_frame(c, 60s, &texts);
  ASSERT_TRUE(f) << "no frame; text messages: " << texts;
  EXPECT_TRUE(texts.empty()) << texts;
  EXPECT_EQ(f->header["type"], "frame");
  EXPECT_EQ(f->header["id"], 2);
  EXPECT_EQ(f->header["width"], 256);
  EXPECT_EQ(f->header["height"], 192);
  EXPECT_EQ(f->header["quality"], "still");
  EXPECT_EQ(f->header["bytes"], f->jpeg.size());
  EXPECT_GT(f->header["hit_pixels"].get<int>(), 1000);
  const Image img = decode_jpeg(f->jpeg);
  ASSERT_EQ(img.width, 256);
  ASSERT_EQ(img.height, 192);

  // The same frame in-process, on a tree built the way the server builds it.
  iso::BuildOptions o;
  o.degree = 3;
  auto tree = iso::RenderTree::build(iso::make_synthetic("sphere", 48), o);
  iso::CpuRenderer renderer(tree);
  iso::FrameRequest req;
  req.camera.eye = {kEye[0], kEye[1], kEye[2]};
  req.camera.target = {kC, kC, kC};
  req.camera.up = {0, 0, 1};
  req.camera.fovy_deg = 40;
  req.camera.width = 256;
  req.camera.height = 192;
  req.isos = {iso::IsoSurface{kIso, {0.9, 0.9, 0.9}, 1.0}};
  req.level = 0;
  req.want_depth = false;
  iso::Frame ref;
  renderer.render(req, ref);
  ASSERT_EQ(ref.rgb.size(), img.rgb.size());
  EXPECT_GE(psnr(img.rgb, ref.rgb), 40.0) << "the served JPEG differs from the in-process render";
}

TEST_F(Live, LatestWinsOverTheSocket) {
  start_sphere();
  WsClient c(port(), "/ws?dataset=sphere");
  ASSERT_TRUE(c.read_text_of_type("hello", 10s));
  // Warm-up: the tree is built before the burst.
  c.send_text(render_request(1, 64, 48).dump());
  ASSERT_TRUE(next_frame(c, 60s));
  for (int id = 10; id < 30; ++id) c.send_text(render_request(id, 320, 240, "interactive").dump());
  std::vector<DecodedFrame> frames;
  std::string texts;
  const auto deadline = Clock::now() + 20s;
  while (Clock::now() < deadline) {
    auto f = next_frame(c, 20s, &texts);
    ASSERT_TRUE(f) << "frames stopped before the still of id 29; texts: " << texts;
    frames.push_back(*f);
    if (f->header["id"] == 29 && f->header["quality"] == "still") break;
  }
  ASSERT_FALSE(frames.empty());
  EXPECT_TRUE(texts.empty()) << texts;
  EXPECT_EQ(frames.back().header["id"], 29) << "the last request must be answered";
  EXPECT_EQ(frames.back().header["quality"], "still");
  EXPECT_EQ(frames.back().header["width"], 320);
  EXPECT_LE(frames.size(), 6u) << "20 requests at once must not give (nearly) 20 frames";
  for (std::size_t i = 1; i < frames.size(); ++i)
    EXPECT_GE(frames[i].header["id"].get<int>(), frames[i - 1].header["id"].get<int>()) << "a frame older than the one before";
  // The latest request replaced the pending ones: its interactive frame comes (then its still), and of the 19
  // before it at most the one(s) already on the device when the burst arrived are answered.
  int latest_interactive = 0, older = 0;
  for (const auto& f : frames) {
    if (f.header["quality"] == "interactive") {
      EXPECT_LT(f.header["ratio"].get<double>(), 1.0);
      EXPECT_LT(f.header["width"].get<int>(), 320);
      EXPECT_EQ(f.header["request_width"], 320);
    }
    if (f.header["id"] == 29 && f.header["quality"] == "interactive") ++latest_interactive;
    if (f.header["id"] != 29) ++older;
  }
  EXPECT_EQ(latest_interactive, 1) << "the latest interactive request (id 29) was not rendered as interactive";
  EXPECT_LE(older, 2) << "replaced requests were answered";
}

TEST_F(Live, SixteenSessionsShareTheServerFairly) {
  start_sphere();
  {
    WsClient warm(port(), "/ws?dataset=sphere");
    warm.send_text(render_request(1, 32, 24).dump());
    ASSERT_TRUE(next_frame(warm, 60s)) << "warm-up frame";
  }
  constexpr int kSessions = 16;
  std::vector<std::unique_ptr<WsClient>> clients;
  for (int i = 0; i < kSessions; ++i) {
    clients.push_back(std::make_unique<WsClient>(port(), "/ws?dataset=sphere"));
    ASSERT_TRUE(clients.back()->read_text_of_type("hello", 10s)) << "session " << i;
  }
  std::vector<int> counts(kSessions, 0);
  std::vector<std::string> problems(kSessions);
  const auto start = Clock::now() + 200ms;  // every thread starts requesting at the same moment
  const auto end = start + 3s;
  std::vector<std::thread> threads;
  for (int i = 0; i < kSessions; ++i)
    threads.emplace_back([&, i] {
      WsClient& c = *clients[i];
      std::this_thread::sleep_until(start);
      // Two outstanding: one rendering, one pending; each frame that arrives asks for the next.
      std::int64_t id = 1;
      c.send_text(render_request(id++, 96, 72).dump());
      c.send_text(render_request(id++, 96, 72).dump());
      std::int64_t last = 0;
      while (Clock::now() < end) {
        std::string texts;
        auto f = next_frame(c, std::chrono::duration_cast<std::chrono::milliseconds>(end - Clock::now()) + 2s, &texts);
        if (!texts.empty()) problems[i] += texts;
        if (!f) {
          if (Clock::now() < end) problems[i] += "no frame for 2 s; ";
          break;
        }
        if (f->header["id"].get<std::int64_t>() <= last) problems[i] += "ids not increasing; ";
        last = f->header["id"].get<std::int64_t>();
        if (Clock::now() <= end) ++counts[i];
        c.send_text(render_request(id++, 96, 72).dump());
      }
    });
  for (auto& t : threads) t.join();
  double mean = 0;
  for (int n : counts) mean += double(n) / kSessions;
  for (int i = 0; i < kSessions; ++i) EXPECT_TRUE(problems[i].empty()) << "session " << i << ": " << problems[i];
  ASSERT_GE(mean, 5.0) << "too few frames to judge fairness";
  std::string all;
  for (int n : counts) all += std::to_string(n) + " ";
  for (int i = 0; i < kSessions; ++i)
    EXPECT_NEAR(counts[i], mean, 0.25 * mean) << "session " << i << "; counts: " << all;
}

/// Parses a float32 C-order 2D .npy file.
struct Npy {
  int rows = 0, cols = 0;
  std::vector<float> data;
};
Npy parse_npy(const std::string& b) {
  if (b.size() < 10 || b.compare(0, 6, "\x93NUMPY") != 0) throw std::runtime_error("not an .npy file");
  std::size_t hlen = 0, at = 0;
  if (b[6] == 1) {
    hlen = std::uint8_t(b[8]) | (std::size_t(std::uint8_t(b[9])) << 8);
    at = 10;
  } else {
    hlen = std::uint8_t(b[8]) | (std::size_t(std::uint8_t(b[9])) << 8) | (std::size_t(std::uint8_t(b[10])) << 16) |
           (std::size_t(std::uint8_t(b[11])) << 24);
    at = 12;
  }
  const std::string header = b.substr(at, hlen);
  if (header.find("'<f4'") == std::string::npos) throw std::runtime_error("dtype is not <f4: " + header);
  if (header.find("'fortran_order': False") == std::string::npos) throw std::runtime_error("not C order: " + header);
  const auto s = header.find("'shape': (");
  if (s == std::string::npos) throw std::runtime_error("no shape: " + header);
  Npy n;
  if (std::sscanf(header.c_str() + s, "'shape': (%d, %d)", &n.rows, &n.cols) != 2) throw std::runtime_error(header);
  const std::size_t data_at = at + hlen;
  if (b.size() != data_at + std::size_t(n.rows) * n.cols * 4) throw std::runtime_error(".npy size does not match its shape");
  n.data.resize(std::size_t(n.rows) * n.cols);
  std::memcpy(n.data.data(), b.data() + data_at, n.data.size() * 4);
  return n;
}

TEST_F(Live, HttpApi) {
  start_sphere();
  // Starting (503) while the preload builds, then ready with the tree resident.
  auto first = http_request(port(), "GET", "/api/health");
  if (first.status == 503) EXPECT_EQ(json::parse(first.body)["state"], "starting") << first.body;
  else EXPECT_EQ(first.status, 200) << first.body;
  auto health = wait_ready();
  EXPECT_EQ(health.status, 200);
  const json h = json::parse(health.body);
  EXPECT_EQ(h["status"], "ok");
  EXPECT_EQ(h["state"], "ready");
  ASSERT_EQ(h["resident"].size(), 1u) << health.body;
  EXPECT_EQ(h["resident"][0]["dataset"], "sphere");
  EXPECT_EQ(h["resident"][0]["degree"], 3);
  EXPECT_FALSE(h.value("instance", std::string()).empty()) << health.body;
  EXPECT_EQ(health.headers["x-isowave-instance"], h["instance"]);
  EXPECT_EQ(h.value("protocol", 0), 1) << health.body;
  EXPECT_EQ(h.value("datasets", 0), 1) << health.body;

  auto ds = http_request(port(), "GET", "/api/datasets");
  ASSERT_EQ(ds.status, 200) << ds.body;
  const json list = json::parse(ds.body)["datasets"];
  ASSERT_EQ(list.size(), 1u);
  EXPECT_EQ(list[0]["name"], "sphere");
  EXPECT_EQ(list[0]["dims"], json({48, 48, 48}));
  ASSERT_EQ(list[0]["histogram"].size(), 256u);
  std::uint64_t total = 0;
  for (const auto& v : list[0]["histogram"]) total += v.get<std::uint64_t>();
  EXPECT_EQ(total, 48u * 48 * 48) << "every sample belongs to one bin";

  json body = render_request(7, 160, 120);
  body.erase("type");
  auto jpg = http_request(port(), "POST", "/api/render", body.dump());
  ASSERT_EQ(jpg.status, 200) << jpg.body;
  EXPECT_EQ(jpg.content_type, "image/jpeg");
  const Image img = decode_jpeg(jpg.body);
  EXPECT_EQ(img.width, 160);
  EXPECT_EQ(img.height, 120);

  // Depth: an odd size, so the centre pixel's ray is the optical axis through the sphere's centre.
  json dbody = render_request(8, 65, 49);
  dbody.erase("type");
  dbody["output"] = "depth";
  dbody["precision"] = "double";
  auto dep = http_request(port(), "POST", "/api/render", dbody.dump());
  ASSERT_EQ(dep.status, 200) << dep.body;
  EXPECT_EQ(dep.content_type, "application/x-npy");
  const Npy npy = parse_npy(dep.body);
  ASSERT_EQ(npy.rows, 49);
  ASSERT_EQ(npy.cols, 65);
  auto at = [&](int r, int c) { return npy.data[std::size_t(r) * npy.cols + c]; };
  const double dist = std::sqrt(70.0 * 70 + 50.0 * 50 + 40.0 * 40);
  EXPECT_NEAR(at(24, 32), dist - kRadius, 1e-3) << "centre depth is not the analytic eye-to-sphere distance";
  for (auto [r, c] : {std::pair{0, 0}, {0, 64}, {48, 0}, {48, 64}}) EXPECT_EQ(at(r, c), std::numeric_limits<float>::infinity());
  std::size_t finite = 0;
  for (float v : npy.data) {
    finite += std::isfinite(v) ? 1 : 0;
    EXPECT_TRUE(std::isfinite(v) || v == std::numeric_limits<float>::infinity());
    if (std::isfinite(v)) {
      EXPECT_GE(v, dist - kRadius - 1e-3);
    }
  }
  EXPECT_GT(finite, 200u);

  json pbody = dbody;
  pbody.erase("output");
  pbody["x"] = 32;
  pbody["y"] = 24;
  auto pick = http_request(port(), "POST", "/api/pick", pbody.dump());
  ASSERT_EQ(pick.status, 200) << pick.body;
  const json p = json::parse(pick.body);
  EXPECT_EQ(p["type"], "pick");
  EXPECT_EQ(p["id"], 8);
  ASSERT_EQ(p["hit"], true) << pick.body;
  EXPECT_NEAR(p["value"].get<double>(), kIso, 1e-3);
  EXPECT_NEAR(p["depth"].get<double>(), dist - kRadius, 1e-3);

  auto bad = http_request(port(), "POST", "/api/render", "{nope");
  EXPECT_EQ(bad.status, 400);
  EXPECT_EQ(json::parse(bad.body)["error"]["code"], "bad_json");
  json nods = body;
  nods["dataset"] = "nope";
  auto unknown = http_request(port(), "POST", "/api/render", nods.dump());
  EXPECT_EQ(unknown.status, 404);
  EXPECT_EQ(json::parse(unknown.body)["error"]["code"], "unknown_dataset");

  auto metrics = http_request(port(), "GET", "/metrics");
  ASSERT_EQ(metrics.status, 200);
  EXPECT_NE(metrics.content_type.find("text/plain"), std::string::npos);
  EXPECT_NE(metrics.body.find("isowave_frames_total"), std::string::npos) << metrics.body;
  EXPECT_NE(metrics.body.find("_bucket{"), std::string::npos) << metrics.body;
}

TEST_F(Live, StaticFilesRefuseTraversal) {
  TempDir tmp;
  const std::string web = tmp.path() + "/web";
  std::filesystem::create_directories(web + "/js");
  const std::string index = "<html>isowave test index</html>";
  const std::string secret = "TOPSECRET-7f3a91";
  std::ofstream(web + "/index.html") << index;
  std::ofstream(tmp.path() + "/secret.txt") << secret;
  start_sphere({"--web-root", web});
  auto root = http_request(port(), "GET", "/");
  EXPECT_EQ(root.status, 200);
  EXPECT_EQ(root.body, index);
  EXPECT_NE(root.content_type.find("text/html"), std::string::npos);
  EXPECT_EQ(http_request(port(), "GET", "/index.html").body, index);
  for (const std::string& target : std::vector<std::string>
       {std::string("/../secret.txt"), std::string("/%2e%2e/secret.txt"), std::string("/%2E%2E/secret.txt"),
        std::string("/js/../../secret.txt"), std::string("/js/%2e%2e/%2e%2e/secret.txt"),
        std::string("/..%2fsecret.txt"), std::string("/%2e%2e%2fsecret.txt"), std::string("/..%5csecret.txt"),
        "/" + tmp.path() + "/secret.txt", tmp.path() + "/secret.txt", std::string("/%00")}) {
    HttpResult r;
    try {
      r = http_request(port(), "GET", target);
    } catch (const std::exception& e) {
      ADD_FAILURE() << target << ": " << e.what();
      continue;
    }
    EXPECT_TRUE(r.status == 404 || r.status == 400) << target << " answered " << r.status;
    EXPECT_EQ(r.body.find(secret), std::string::npos) << target << " leaked the file";
  }
}

TEST_F(Live, BadInputsAreAnsweredWhileAnotherSessionKeepsRendering) {
  start_sphere();
  WsClient renderer(port(), "/ws?dataset=sphere");
  ASSERT_TRUE(renderer.read_text_of_type("hello", 10s));
  // Session B renders back to back the whole time; it records when each frame came.
  std::atomic<bool> stop{false};
  std::mutex times_mutex;
  std::vector<Clock::time_point> times;
  std::string b_problems;
  std::thread b([&] {
    std::int64_t id = 1;
    while (!stop) {
      renderer.send_text(render_request(id++, 96, 72).dump());
      std::string texts;
      auto f = next_frame(renderer, 10s, &texts);
      std::lock_guard<std::mutex> lock(times_mutex);
      if (!texts.empty()) b_problems += texts;
      if (!f) {
        b_problems += "no frame within 10 s; ";
        return;
      }
      times.push_back(Clock::now());
    }
  });
  auto frames_so_far = [&] {
    std::lock_guard<std::mutex> lock(times_mutex);
    return times.size();
  };
  auto wait_frames = [&](std::size_t n) {
    const auto deadline = Clock::now() + 60s;
    while (frames_so_far() < n && Clock::now() < deadline) std::this_thread::sleep_for(5ms);  // polls B's counter
    return frames_so_far() >= n;
  };
  ASSERT_TRUE(wait_frames(1)) << "session B never got a frame: " << b_problems;
  const auto table_start = Clock::now();

  WsClient a(port(), "/ws?dataset=sphere");
  ASSERT_TRUE(a.read_text_of_type("hello", 10s));
  const std::string eye_overflow =
      R"({"type":"render","id":5,"camera":{"eye":[1e400,0,0],"target":[23.5,23.5,23.5]},"iso":[{"value":225}]})";
  auto with = [](std::int64_t id, const std::function<void(json&)>& edit) {
    json j = render_request(id, 96, 72);
    edit(j);
    return j.dump();
  };
  json five = json::array();
  for (int i = 0; i < 5; ++i) five.push_back({{"value", 100 + 20 * i}});
  struct Case {
    std::string name, text, code, field;
    std::optional<std::int64_t> id;
  };
  const std::vector<Case> cases = {
      {"malformed JSON", "{\"type\":\"render\",", "bad_json", "", std::nullopt},
      {"not an object", "[1,2,3]", "bad_json", "", std::nullopt},
      {"eye of the wrong type", with(3, [](json& j) { j["camera"]["eye"] = "here"; }), "bad_request", "camera.eye", 3},
      {"width as a string", with(4, [](json& j) { j["width"] = "96"; }), "bad_request", "width", 4},
      {"1e400 in the camera", eye_overflow, "bad_request", "camera.eye[0]", 5},
      {"eye equal to target", with(6, [](json& j) { j["camera"]["eye"] = j["camera"]["target"]; }), "bad_request", "camera", 6},
      {"zero width", with(7, [](json& j) { j["width"] = 0; }), "bad_request", "width", 7},
      {"huge width", with(8, [](json& j) { j["width"] = 100000; }), "too_large", "width", 8},
      {"too many pixels", with(9, [](json& j) { j["width"] = 8000; j["height"] = 8000; }), "too_large", "width", 9},
      {"unknown dataset", with(10, [](json& j) { j["dataset"] = "nope"; }), "unknown_dataset", "dataset", 10},
      {"dataset with ../", with(11, [](json& j) { j["dataset"] = "../sphere"; }), "bad_request", "dataset", 11},
      {"unknown type", with(12, [](json& j) { j["type"] = "explode"; }), "bad_request", "type", 12},
      {"no type", with(13, [](json& j) { j.erase("type"); }), "bad_request", "type", 13},
      {"5 isosurfaces", with(14, [&](json& j) { j["iso"] = five; }), "bad_request", "iso", 14},
      {"level 99", with(15, [](json& j) { j["level"] = 99; }), "bad_request", "level", 15},
      {"level beyond the dataset", with(16, [](json& j) { j["level"] = 14; }), "bad_request", "level", 16},
      {"null fovy", with(17, [](json& j) { j["camera"]["fovy"] = nullptr; }), "bad_request", "camera.fovy", 17},
      {"pick before any render", R"({"type":"pick","id":18,"x":1,"y":1})", "bad_request", "", 18},
  };
  for (const auto& c : cases) {
    a.send_text(c.text);
    auto m = a.read(10s);
    ASSERT_TRUE(m) << c.name << ": no answer";
    ASSERT_FALSE(m->binary) << c.name << ": got a frame";
    const json e = json::parse(m->data);
    EXPECT_EQ(e["type"], "error") << c.name << ": " << m->data;
    EXPECT_EQ(e.value("code", ""), c.code) << c.name << ": " << m->data;
    EXPECT_EQ(e.value("field", ""), c.field) << c.name << ": " << m->data;
    if (c.id) {
      EXPECT_EQ(e.value("id", -1), *c.id) << c.name << ": " << m->data;
    }
    EXPECT_FALSE(a.closed()) << c.name << " closed the session";
  }
  a.send_binary(std::string(16, '\x01'));
  {
    auto m = a.read(10s);
    ASSERT_TRUE(m) << "binary message: no answer";
    ASSERT_FALSE(m->binary);
    const json e = json::parse(m->data);
    EXPECT_EQ(e.value("code", ""), "bad_request") << m->data;
    EXPECT_EQ(e.value("field", ""), "") << m->data;
  }
  // After all that the session still renders.
  a.send_text(render_request(40, 64, 48).dump());
  std::string texts;
  auto f = next_frame(a, 30s, &texts);
  ASSERT_TRUE(f) << "session A stopped rendering after the bad inputs: " << texts;
  EXPECT_EQ(f->header["id"], 40);
  // An oversized message closes that session only, with 1009.
  a.send_text(R"({"type":"hello","id":41,"pad":")" + std::string(70 * 1024, 'x') + "\"}");
  ASSERT_TRUE(a.wait_closed(10s)) << "a 70 KiB message did not close the session";
  EXPECT_EQ(a.close_code(), 1009) << a.close_reason();
  // B went on the whole time, and still goes on after A's close.
  const std::size_t before = frames_so_far();
  ASSERT_TRUE(wait_frames(before + 2)) << "session B stopped after A's close: " << b_problems;
  const auto table_end = Clock::now();
  stop = true;
  b.join();
  EXPECT_TRUE(b_problems.empty()) << b_problems;
  std::lock_guard<std::mutex> lock(times_mutex);
  std::vector<Clock::time_point> marks = {table_start};
  for (auto t : times)
    if (t > table_start && t < table_end) marks.push_back(t);
  marks.push_back(table_end);
  for (std::size_t i = 1; i < marks.size(); ++i)
    EXPECT_LT(marks[i] - marks[i - 1], 2s) << "session B got no frame for over 2 s during the table";
}

TEST_F(Live, TokenIsRequiredExceptForHealth) {
  start_sphere({"--token", "s3cret"});
  std::string body;
  EXPECT_EQ(ws_upgrade_status(port(), "/ws?dataset=sphere", &body), 401);
  EXPECT_NE(body.find("unauthorized"), std::string::npos) << body;
  EXPECT_EQ(ws_upgrade_status(port(), "/ws?dataset=sphere&token=wrong"), 401);
  EXPECT_EQ(ws_upgrade_status(port(), "/ws?dataset=sphere&token=s3cre"), 401);
  {
    WsClient c(port(), "/ws?dataset=sphere&token=s3cret");
    EXPECT_TRUE(c.read_text_of_type("hello", 10s));
  }
  EXPECT_EQ(wait_ready().status, 200);
  json body_json = render_request(1, 64, 48);
  body_json.erase("type");
  auto none = http_request(port(), "POST", "/api/render", body_json.dump());
  EXPECT_EQ(none.status, 401);
  EXPECT_EQ(json::parse(none.body)["error"]["code"], "unauthorized");
  EXPECT_EQ(http_request(port(), "POST", "/api/render", body_json.dump(), {{"Authorization", "Bearer wrong"}}).status, 401);
  EXPECT_EQ(http_request(port(), "GET", "/metrics").status, 401);
  EXPECT_EQ(http_request(port(), "GET", "/api/datasets").status, 401);
  auto ok = http_request(port(), "POST", "/api/render", body_json.dump(), {{"Authorization", "Bearer s3cret"}});
  EXPECT_EQ(ok.status, 200) << ok.body;
  EXPECT_EQ(ok.content_type, "image/jpeg");
  EXPECT_EQ(http_request(port(), "GET", "/api/datasets?token=s3cret").status, 200);
}

TEST_F(Live, WrongTokensAreThrottledPerAddress) {
  start_sphere({"--token", "s3cret", "--max-auth-failures", "3"});
  for (int i = 0; i < 3; ++i) EXPECT_EQ(http_request(port(), "GET", "/api/datasets?token=guess" + std::to_string(i)).status, 401);
  // Throttled now: even the right token is refused with 429 and a Retry-After, on HTTP and on the upgrade.
  auto r = http_request(port(), "GET", "/api/datasets?token=s3cret");
  EXPECT_EQ(r.status, 429) << r.body;
  EXPECT_EQ(json::parse(r.body)["error"]["code"], "busy");
  ASSERT_TRUE(r.headers.count("retry-after"));
  EXPECT_GT(std::stoi(r.headers["retry-after"]), 50);
  EXPECT_EQ(ws_upgrade_status(port(), "/ws?dataset=sphere&token=s3cret"), 429);
  EXPECT_EQ(wait_ready().status, 200) << "health needs no token and is never throttled";
  EXPECT_EQ(server_->log().find("s3cret"), std::string::npos) << "the token was logged";
  EXPECT_EQ(server_->log().find("guess"), std::string::npos) << "a tried token was logged";
}

TEST_F(Live, PrivateStaticFilesNeedTheTokenOrTheCookieThePageSets) {
  start_sphere({"--token", "s3cret", "--private-static"});
  EXPECT_EQ(http_request(port(), "GET", "/").status, 401);
  EXPECT_EQ(http_request(port(), "GET", "/js/main.js").status, 401);
  EXPECT_EQ(http_request(port(), "GET", "/no-such-file").status, 401) << "without the token, nothing says what exists";
  auto page = http_request(port(), "GET", "/?token=s3cret");
  ASSERT_EQ(page.status, 200);
  ASSERT_TRUE(page.headers.count("set-cookie"));
  const std::string cookie = page.headers["set-cookie"];
  EXPECT_NE(cookie.find("HttpOnly"), std::string::npos) << cookie;
  EXPECT_NE(cookie.find("SameSite=Strict"), std::string::npos) << cookie;
  const std::string pair = cookie.substr(0, cookie.find(';'));
  EXPECT_EQ(http_request(port(), "GET", "/js/main.js", {}, {{"Cookie", "theme=dark; " + pair}}).status, 200);
  EXPECT_EQ(http_request(port(), "GET", "/js/main.js", {}, {{"Cookie", "isowave_token=wrong"}}).status, 401);
  // The cookie opens static files only: the API still wants the token itself.
  EXPECT_EQ(http_request(port(), "GET", "/api/datasets", {}, {{"Cookie", pair}}).status, 401);
}

TEST_F(Live, SigtermDuringABigFrameExitsCleanly) {
  start({"--dataset", "ml=synth:marschner-lobb:96,preload=3"});
  WsClient c(port(), "/ws?dataset=ml");
  ASSERT_TRUE(c.read_text_of_type("hello", 10s));
  json small = {{"type", "render"}, {"id", 1}, {"camera", {{"eye", {200, -150, 140}}, {"target", {47.5, 47.5, 47.5}}}},
                {"iso", json::array({{{"value", 0.5}}})}, {"width", 32}, {"height", 24}, {"level", 0}, {"degree", 3}};
  c.send_text(small.dump());
  ASSERT_TRUE(next_frame(c, 60s)) << "the tree was not built";
  json big = small;
  big["id"] = 2;
  big["width"] = 4096;  // 16 MP, the pixel limit: seconds of work on 2 cores, so only a cancel ends it in time
  big["height"] = 4096;
  c.send_text(big.dump());
  std::this_thread::sleep_for(100ms);  // the scenario: SIGTERM while the big frame renders
  const auto t0 = Clock::now();
  auto status = server_->terminate_and_wait(2s);
  const double took = std::chrono::duration<double>(Clock::now() - t0).count();
  ASSERT_TRUE(status) << "the server did not exit within 2 s of SIGTERM";
  EXPECT_EQ(*status, 0);
  EXPECT_LT(took, 2.0);
  ASSERT_TRUE(c.wait_closed(2s)) << "the client saw no close";
  // SIGTERM drains: 1012 (service restart) tells the client to reconnect at once, to another server.
  EXPECT_TRUE(c.close_code() == 1012 || (c.close_code() == 0 && c.close_reason() == "closed"))
      << "close code " << c.close_code() << " (" << c.close_reason() << ")";
}

TEST_F(Live, InstanceNameIsInHelloFramesAndHeaders) {
  start_sphere({"--instance", "box-7"});
  WsClient c(port(), "/ws?dataset=sphere");
  auto hello = c.read_text_of_type("hello", 10s);
  ASSERT_TRUE(hello);
  EXPECT_EQ(json::parse(*hello)["instance"], "box-7");
  c.send_text(render_request(1, 32, 24).dump());
  auto frame = next_frame(c, 60s);
  ASSERT_TRUE(frame);
  EXPECT_EQ(frame->header["instance"], "box-7");
  json body = render_request(2, 32, 24);
  body.erase("type");
  auto r = http_request(port(), "POST", "/api/render", body.dump(), {{"Content-Type", "application/json"}});
  ASSERT_EQ(r.status, 200) << r.body;
  EXPECT_EQ(r.headers["x-isowave-instance"], "box-7");
  EXPECT_EQ(http_request(port(), "GET", "/api/datasets").headers["x-isowave-instance"], "box-7");
}

TEST_F(Live, RenderTakesTheDatasetFromTheUrlForProxies) {
  start({"--dataset", "sphere=synth:sphere:48,preload=3", "--dataset", "other=synth:sphere:32"});
  json body = render_request(1, 32, 24);
  body.erase("type");
  body.erase("dataset");
  const std::map<std::string, std::string> ct = {{"Content-Type", "application/json"}};
  auto r = http_request(port(), "POST", "/api/render?dataset=sphere", body.dump(), ct);
  ASSERT_EQ(r.status, 200) << r.body;
  EXPECT_EQ(r.headers["x-isowave-dataset"], "sphere");
  body["dataset"] = "sphere";
  EXPECT_EQ(http_request(port(), "POST", "/api/render?dataset=sphere", body.dump(), ct).status, 200);
  auto clash = http_request(port(), "POST", "/api/render?dataset=other", body.dump(), ct);
  EXPECT_EQ(clash.status, 400) << clash.body;
  EXPECT_EQ(json::parse(clash.body)["error"]["field"], "dataset");
  auto unknown = http_request(port(), "POST", "/api/render?dataset=nope", json::object({{"camera", body["camera"]}}).dump(), ct);
  EXPECT_EQ(unknown.status, 404) << unknown.body;
}

TEST_F(Live, AdminDrainNeedsItsTokenThenClosesSessionsWith1012AndExits) {
  TempDir dir;
  const std::string token_file = dir.path() + "/admin";
  std::ofstream(token_file) << "adm1n\n";
  // The user token is not the admin token, and the admin token is not a user token.
  start_sphere({"--token", "user", "--admin-token-file", token_file, "--max-auth-failures", "2"});
  ASSERT_EQ(wait_ready().status, 200);
  // Health is open to probes, but names the datasets resident only to a holder of the token.
  EXPECT_TRUE(json::parse(http_request(port(), "GET", "/api/health").body)["resident"].empty());
  EXPECT_EQ(json::parse(http_request(port(), "GET", "/api/health?token=user").body)["resident"].size(), 1u);
  // Wrong admin tokens are throttled on their own: they do not lock the client out of the user API.
  for (int i = 0; i < 2; ++i)
    EXPECT_EQ(http_request(port(), "POST", "/api/admin/drain", {}, {{"Authorization", "Bearer guess"}}).status, 401);
  auto locked = http_request(port(), "POST", "/api/admin/drain", {}, {{"Authorization", "Bearer adm1n"}});
  EXPECT_EQ(locked.status, 429) << locked.body;
  EXPECT_TRUE(locked.headers.count("retry-after"));
  EXPECT_EQ(http_request(port(), "GET", "/api/datasets?token=user").status, 200);
  server_.reset();
  start_sphere({"--token", "user", "--admin-token-file", token_file});
  ASSERT_EQ(wait_ready().status, 200);
  WsClient c(port(), "/ws?dataset=sphere&token=user");
  ASSERT_TRUE(c.read_text_of_type("hello", 10s));
  EXPECT_EQ(http_request(port(), "POST", "/api/admin/drain", {}, {{"Authorization", "Bearer user"}}).status, 401);
  EXPECT_EQ(http_request(port(), "POST", "/api/admin/drain?token=adm1n").status, 401) << "only as a bearer";
  EXPECT_EQ(http_request(port(), "GET", "/api/datasets", {}, {{"Authorization", "Bearer adm1n"}}).status, 401);
  auto d = http_request(port(), "POST", "/api/admin/drain", {}, {{"Authorization", "Bearer adm1n"}});
  ASSERT_EQ(d.status, 202) << d.body;
  EXPECT_EQ(json::parse(d.body)["state"], "draining");
  ASSERT_TRUE(c.wait_closed(5s)) << "the session was not closed by the drain";
  EXPECT_EQ(c.close_code(), 1012) << c.close_reason();
  // No WebSocket or render is left: the server exits 0 on its own.
  auto status = server_->wait_exit(5s);
  ASSERT_TRUE(status) << "the drained server did not exit";
  EXPECT_EQ(*status, 0);
  EXPECT_NE(server_->log().find("shutdown: drained"), std::string::npos);
  EXPECT_EQ(server_->log().find("adm1n"), std::string::npos) << "the admin token was logged";
}

TEST_F(Live, AdminDrainIsOffWithoutItsToken) {
  start_sphere();
  auto r = http_request(port(), "POST", "/api/admin/drain", {}, {{"Authorization", "Bearer x"}});
  EXPECT_EQ(r.status, 403) << r.body;
  EXPECT_EQ(wait_ready().status, 200) << "the server drained";
}

}  // namespace
}  // namespace isotest
