// Server messages: each one's JSON parses and has its keys (and only keys its schema knows), pack/unpack
// round trips, and the error-code tables.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>

#include <nlohmann/json.hpp>

#include "iso/proto/messages.h"
#include "iso/render_tree.h"
#include "iso/synthetic.h"

using namespace iso::proto;
using nlohmann::json;

namespace {

json schema(const std::string& name) {
  std::ifstream in(std::string(ISO_PROTO_DIR) + "/schema/" + name + ".schema.json");
  if (!in) ADD_FAILURE() << "no schema " << name;
  std::stringstream ss;
  ss << in.rdbuf();
  return json::parse(ss.str());
}

/// The message has every key the schema requires, no key the schema does not list, and the listed `type` const.
void expect_matches_schema(const json& msg, const std::string& name) {
  SCOPED_TRACE(name);
  const json s = schema(name);
  ASSERT_TRUE(s.contains("properties"));
  EXPECT_NE(s.value("$id", std::string()).find("/v1/"), std::string::npos);
  for (const auto& k : s.value("required", json::array())) EXPECT_TRUE(msg.contains(k.get<std::string>())) << k;
  for (const auto& [k, v] : msg.items()) {
    EXPECT_TRUE(s["properties"].contains(k)) << "key " << k << " is not in the schema";
    if (!s["properties"].contains(k)) continue;
    const json& p = s["properties"][k];
    if (p.contains("const")) {
      EXPECT_EQ(v, p["const"]) << k;
    }
    if (p.contains("type") && p["type"].is_string()) {
      const std::string t = p["type"].get<std::string>();
      if (t == "integer") {
        EXPECT_TRUE(v.is_number_integer()) << k;
      } else if (t == "number") {
        EXPECT_TRUE(v.is_number()) << k;
      } else if (t == "string") {
        EXPECT_TRUE(v.is_string()) << k;
      } else if (t == "boolean") {
        EXPECT_TRUE(v.is_boolean()) << k;
      } else if (t == "array") {
        EXPECT_TRUE(v.is_array()) << k;
      } else if (t == "object") {
        EXPECT_TRUE(v.is_object()) << k;
      }
    }
  }
}

FrameHeader sample_header() {
  FrameHeader h;
  h.id = 42;
  h.dataset = std::string(300, 'd');  // a header over 255 bytes: the length's second byte is used
  h.width = 400;
  h.height = 300;
  h.request_width = 800;
  h.request_height = 600;
  h.ratio = 0.5;
  h.quality = Quality::interactive;
  h.degree = 2;
  h.level_min = 1;
  h.level_max = 3;
  h.render_ms = 12.5;
  h.encode_ms = 1.25;
  h.queue_ms = 0.75;
  h.hit_pixels = 12345;
  h.bytes = 999;  // overwritten by pack_frame
  h.jpeg_quality = 70;
  return h;
}

}  // namespace

TEST(ProtoSerialize, ErrorCodeNamesAndHttpStatus) {
  const std::vector<std::tuple<ErrorCode, const char*, int>> table = {
      {ErrorCode::bad_json, "bad_json", 400},         {ErrorCode::bad_request, "bad_request", 400},
      {ErrorCode::unknown_dataset, "unknown_dataset", 404}, {ErrorCode::too_large, "too_large", 413},
      {ErrorCode::busy, "busy", 429},                 {ErrorCode::unauthorized, "unauthorized", 401},
      {ErrorCode::internal, "internal", 500}};
  for (const auto& [code, name, status] : table) {
    EXPECT_EQ(to_string(code), name);
    EXPECT_EQ(http_status(code), status) << name;
  }
}

TEST(ProtoSerialize, DatasetNames) {
  for (const char* ok : {"foot", "foot_128", "ct-head.v2", "A", "a.b"}) EXPECT_TRUE(is_valid_dataset_name(ok)) << ok;
  for (const char* bad : {"", ".", "..", "../etc", "a/b", "a\\b", ".hidden", "a..b", "a b", "a\tb", "caf\xc3\xa9"})
    EXPECT_FALSE(is_valid_dataset_name(bad)) << bad;
  EXPECT_TRUE(is_valid_dataset_name(std::string(64, 'a')));
  EXPECT_FALSE(is_valid_dataset_name(std::string(65, 'a')));
}

TEST(ProtoSerialize, PackUnpackRoundTrip) {
  const FrameHeader h = sample_header();
  const std::vector<std::uint8_t> jpeg = {0xFF, 0xD8, 0xFF, 0xE0, 1, 2, 3, 0, 0xFF, 0xD9};
  const std::vector<std::uint8_t> msg = pack_frame(h, jpeg);
  const std::string header_text = frame_header_json([&] {
    FrameHeader c = h;
    c.bytes = jpeg.size();
    return c;
  }());
  ASSERT_EQ(msg.size(), 4 + header_text.size() + jpeg.size());
  const std::uint32_t n = msg[0] | (msg[1] << 8) | (msg[2] << 16) | (static_cast<std::uint32_t>(msg[3]) << 24);
  EXPECT_EQ(n, header_text.size());
  EXPECT_GT(msg[1], 0);  // little-endian, not a single byte

  const UnpackedFrame u = unpack_frame(msg);
  EXPECT_EQ(u.header_json, header_text);
  EXPECT_EQ(std::vector<std::uint8_t>(u.jpeg.begin(), u.jpeg.end()), jpeg);
  const FrameHeader back = parse_frame_header(u.header_json);
  EXPECT_EQ(back.id, 42);
  EXPECT_EQ(back.dataset, h.dataset);
  EXPECT_EQ(back.width, 400);
  EXPECT_EQ(back.height, 300);
  EXPECT_EQ(back.request_width, 800);
  EXPECT_EQ(back.request_height, 600);
  EXPECT_EQ(back.ratio, 0.5);
  EXPECT_EQ(back.quality, Quality::interactive);
  EXPECT_EQ(back.degree, 2);
  EXPECT_EQ(back.level_min, 1);
  EXPECT_EQ(back.level_max, 3);
  EXPECT_EQ(back.render_ms, 12.5);
  EXPECT_EQ(back.encode_ms, 1.25);
  EXPECT_EQ(back.queue_ms, 0.75);
  EXPECT_EQ(back.hit_pixels, 12345u);
  EXPECT_EQ(back.bytes, jpeg.size());
  EXPECT_EQ(back.jpeg_quality, 70);

  // An empty image still round-trips.
  const auto empty = unpack_frame(pack_frame(h, {}));
  EXPECT_TRUE(empty.jpeg.empty());
  EXPECT_EQ(parse_frame_header(empty.header_json).bytes, 0u);
}

TEST(ProtoSerialize, UnpackRejectsMalformedMessages) {
  const std::vector<std::uint8_t> msg = pack_frame(sample_header(), std::vector<std::uint8_t>{0xFF, 0xD8});
  auto rejects = [](std::span<const std::uint8_t> m) {
    try {
      unpack_frame(m);
    } catch (const ProtocolError& e) {
      return e.code == ErrorCode::bad_request;
    }
    return false;
  };
  EXPECT_TRUE(rejects(std::span<const std::uint8_t>(msg.data(), 0)));
  EXPECT_TRUE(rejects(std::span<const std::uint8_t>(msg.data(), 3)));
  const std::uint32_t n = msg[0] | (msg[1] << 8);
  EXPECT_TRUE(rejects(std::span<const std::uint8_t>(msg.data(), 4 + n - 1)));  // header cut short
  EXPECT_FALSE(rejects(std::span<const std::uint8_t>(msg.data(), 4 + n)));     // header only: no JPEG bytes
  std::vector<std::uint8_t> bad = msg;
  bad[3] = 0x7f;  // a length far beyond the message
  EXPECT_TRUE(rejects(bad));
  std::vector<std::uint8_t> zero = {0, 0, 0, 0, '{', '}'};
  EXPECT_TRUE(rejects(zero));
  EXPECT_THROW(parse_frame_header("{\"type\":\"error\"}"), ProtocolError);
  EXPECT_THROW(parse_frame_header("not json"), ProtocolError);
}

TEST(ProtoSerialize, FrameHeaderHasItsKeysAndOnlyFiniteNumbers) {
  FrameHeader h = sample_header();
  h.render_ms = std::numeric_limits<double>::quiet_NaN();
  h.ratio = std::numeric_limits<double>::infinity();
  const json j = json::parse(frame_header_json(h));
  for (const char* k : {"type", "id", "dataset", "width", "height", "request_width", "request_height", "ratio",
                        "quality", "degree", "level", "level_min", "level_max", "render_ms", "encode_ms", "queue_ms",
                        "hit_pixels", "bytes", "jpeg_quality", "detail"})
    EXPECT_TRUE(j.contains(k)) << k;
  EXPECT_EQ(j["detail"], "requested");
  EXPECT_EQ(j["type"], "frame");
  EXPECT_EQ(j["level"], 1);  // = level_min
  EXPECT_EQ(j["quality"], "interactive");
  EXPECT_TRUE(j["render_ms"].is_number());
  EXPECT_TRUE(j["ratio"].is_number());
  expect_matches_schema(j, "server/frame");
}

TEST(ProtoSerialize, ErrorMessages) {
  const json a = json::parse(error_json(ErrorCode::bad_request, "camera: eye and target coincide", 7, "camera"));
  EXPECT_EQ(a["type"], "error");
  EXPECT_EQ(a["id"], 7);
  EXPECT_EQ(a["code"], "bad_request");
  EXPECT_EQ(a["field"], "camera");
  EXPECT_EQ(a["message"], "camera: eye and target coincide");
  expect_matches_schema(a, "server/error");
  const json b = json::parse(error_json(ErrorCode::bad_json, "not JSON"));
  EXPECT_FALSE(b.contains("id"));
  EXPECT_FALSE(b.contains("field"));
  expect_matches_schema(b, "server/error");
  // Invalid UTF-8 echoed from a client is replaced, not thrown.
  json replaced;
  EXPECT_NO_THROW(replaced = json::parse(error_json(ErrorCode::unknown_dataset, "no dataset \xff\xfe", 1, "dataset")));
  EXPECT_EQ(replaced["code"], "unknown_dataset");

  const json h = json::parse(http_error_json(ErrorCode::too_large, "too big", "width"));
  EXPECT_EQ(h["error"]["code"], "too_large");
  EXPECT_EQ(h["error"]["message"], "too big");
  EXPECT_EQ(h["error"]["field"], "width");
  expect_matches_schema(h, "http/error");
  EXPECT_FALSE(json::parse(http_error_json(ErrorCode::internal, "x"))["error"].contains("field"));
}

TEST(ProtoSerialize, HelloDatasetsPickStatsHealth) {
  ServerInfo info;
  info.version = "0.1.0";
  info.backends = {"cpu: 2 threads"};
  const json hello = json::parse(hello_json(info, 5));
  EXPECT_EQ(hello["type"], "hello");
  EXPECT_EQ(hello["id"], 5);
  EXPECT_EQ(hello["protocol"], kProtocolVersion);
  EXPECT_EQ(hello["name"], "isowave");
  EXPECT_EQ(hello["version"], "0.1.0");
  EXPECT_EQ(hello["backends"][0], "cpu: 2 threads");
  EXPECT_EQ(hello["limits"]["max_message_bytes"], 64 * 1024);
  EXPECT_EQ(hello["limits"]["max_image_side"], iso::kMaxImageSide);
  EXPECT_EQ(hello["limits"]["max_image_pixels"], iso::kMaxImagePixels);
  EXPECT_EQ(hello["limits"]["max_isosurfaces"], iso::kMaxIsosurfaces);
  EXPECT_EQ(hello["limits"]["max_level"], 15);
  EXPECT_EQ(hello["interactive_budget_ms"], 40);
  EXPECT_EQ(hello["still_delay_ms"], 150);
  expect_matches_schema(hello, "server/hello");

  DatasetInfo d;
  d.name = "foot";
  d.source = "foot.raw.gz";
  d.dims = {64, 32, 16};
  d.spacing = {1, 2, std::numeric_limits<double>::quiet_NaN()};
  d.value_range = {0, 255};
  d.histogram.assign(256, 1);
  d.suggested_isovalue = 80;
  d.degrees_built = {3};
  d.levels = 3;
  const json ws = json::parse(datasets_json({d}, 3));
  EXPECT_EQ(ws["type"], "datasets");
  EXPECT_EQ(ws["id"], 3);
  const json& e = ws["datasets"][0];
  for (const char* k : {"name", "source", "dims", "spacing", "extent", "value_range", "histogram",
                        "suggested_isovalue", "degrees_built", "levels"})
    EXPECT_TRUE(e.contains(k)) << k;
  EXPECT_EQ(e["extent"][1], 62.0);  // (32 - 1) * 2
  EXPECT_TRUE(e["spacing"][2].is_number());
  EXPECT_EQ(e["histogram"].size(), 256u);
  expect_matches_schema(ws, "server/datasets");
  const json http = json::parse(datasets_json({d}, std::nullopt));
  EXPECT_FALSE(http.contains("type"));
  EXPECT_FALSE(http.contains("id"));
  EXPECT_EQ(http["datasets"][0]["name"], "foot");

  PickResult p;
  p.id = 8;
  p.hit = true;
  p.world = {1, 2, 3};
  p.voxel = {1, 1, 1};
  p.value = 79.99;
  p.normal = {0, 0, 1};
  p.surface = 0;
  p.depth = std::numeric_limits<double>::infinity();
  p.level = 1;
  const json pick = json::parse(pick_json(p));
  EXPECT_EQ(pick["type"], "pick");
  EXPECT_EQ(pick["hit"], true);
  EXPECT_EQ(pick["world"][2], 3.0);
  EXPECT_EQ(pick["value"], 79.99);
  EXPECT_EQ(pick["surface"], 0);
  EXPECT_EQ(pick["level"], 1);
  EXPECT_TRUE(pick["depth"].is_number());
  expect_matches_schema(pick, "server/pick");
  p.hit = false;
  const json miss = json::parse(pick_json(p));
  EXPECT_EQ(miss["hit"], false);
  EXPECT_FALSE(miss.contains("world"));
  expect_matches_schema(miss, "server/pick");

  SessionStats st;
  st.id = 4;
  st.frames = 10;
  st.mean_render_ms = std::numeric_limits<double>::quiet_NaN();
  const json stats = json::parse(stats_json(st));
  EXPECT_EQ(stats["type"], "stats");
  EXPECT_EQ(stats["frames"], 10);
  EXPECT_TRUE(stats["mean_render_ms"].is_number());
  expect_matches_schema(stats, "server/stats");

  Health hs;
  hs.dataset_count = 2;
  hs.uptime_s = 1.5;
  hs.resident = {{"head", 3}};
  const json health = json::parse(health_json(info, hs));
  EXPECT_EQ(health["status"], "ok");
  EXPECT_EQ(health["state"], "ready");
  EXPECT_EQ(health["datasets"], 2);
  EXPECT_EQ(health["protocol"], 1);
  EXPECT_EQ(health["resident"][0]["dataset"], "head");
  EXPECT_EQ(health["resident"][0]["degree"], 3);
  expect_matches_schema(health, "http/health");
  for (HealthState s : {HealthState::starting, HealthState::draining}) {
    hs.state = s;
    const json not_ready = json::parse(health_json(info, hs));
    EXPECT_EQ(not_ready["status"], to_string(s));
    EXPECT_EQ(not_ready["state"], to_string(s));
    expect_matches_schema(not_ready, "http/health");
  }
}

// ---- Looking inside: the frame header's legend and the pick's cap and curvature ----

TEST(ProtoSerializeLookInside, LegendIsWrittenWithEveryKeyAndReadBack) {
  FrameHeader h = sample_header();
  EXPECT_FALSE(json::parse(frame_header_json(h)).contains("legend"));  // a plain frame: the header as before
  iso::ColorLegend g;
  g.by = iso::ColorBy::mean_curvature;
  g.map = iso::Colormap::coolwarm;
  g.lo = -0.25;
  g.hi = std::numeric_limits<double>::infinity();  // a server bug: written as 0, never as null
  g.caps = true;
  g.cap_map = iso::Colormap::grey;
  g.cap_lo = 0;
  g.cap_hi = 255;
  h.legend = g;
  const json j = json::parse(frame_header_json(h));
  ASSERT_TRUE(j.contains("legend"));
  const json& l = j["legend"];
  EXPECT_EQ(l, json::parse(R"({"by":"mean_curvature","colormap":"coolwarm","range":[-0.25,0.0],"caps":true,)"
                           R"("cap_colormap":"grey","cap_range":[0.0,255.0]})"));
  expect_matches_schema(j, "server/frame");
  const json ls = schema("common")["$defs"]["legend"];
  for (const auto& k : ls["required"]) EXPECT_TRUE(l.contains(k.get<std::string>())) << k;
  for (const auto& [k, v] : l.items()) EXPECT_TRUE(ls["properties"].contains(k)) << k;

  const FrameHeader back = parse_frame_header(frame_header_json(h));
  ASSERT_TRUE(back.legend.has_value());
  EXPECT_EQ(back.legend->by, iso::ColorBy::mean_curvature);
  EXPECT_EQ(back.legend->map, iso::Colormap::coolwarm);
  EXPECT_EQ(back.legend->lo, -0.25);
  EXPECT_EQ(back.legend->hi, 0.0);
  EXPECT_TRUE(back.legend->caps);
  EXPECT_EQ(back.legend->cap_map, iso::Colormap::grey);
  EXPECT_EQ(back.legend->cap_hi, 255.0);
  // A fixed colour with caps (a section through a plain surface): "caps" is the cut's, not the colouring's.
  iso::ColorLegend fixed_capped;
  fixed_capped.caps = true;
  h.legend = fixed_capped;
  const json fc = json::parse(frame_header_json(h))["legend"];
  EXPECT_EQ(fc["by"], "fixed");
  EXPECT_EQ(fc["caps"], true);
  EXPECT_TRUE(parse_frame_header(frame_header_json(h)).legend->caps);
  h.legend = g;
  // A malformed legend is refused naming it.
  json bad = j;
  bad["legend"]["colormap"] = "jet";
  EXPECT_THROW(parse_frame_header(bad.dump()), ProtocolError);
  bad = j;
  bad["legend"].erase("cap_range");
  try {
    parse_frame_header(bad.dump());
    ADD_FAILURE() << "a legend without cap_range was read";
  } catch (const ProtocolError& e) {
    EXPECT_EQ(e.field, "legend.cap_range");
  }
}

TEST(ProtoSerializeLookInside, FrameLegendOnlyForColouredOrCappedFrames) {
  iso::BuildOptions b;
  b.degree = 2;
  const auto tree = iso::RenderTree::build(iso::make_synthetic("sphere", 12), b);
  iso::FrameRequest r;
  EXPECT_FALSE(frame_legend(*tree, r).has_value());  // fixed colour, no cut
  r.clip.push_back(iso::ClipPlane{{1, 0, 0}, 5, false});
  EXPECT_FALSE(frame_legend(*tree, r).has_value());  // a cut without caps changes no colour
  r.crop.enabled = true;
  r.crop.hi = {5, 5, 5};
  const auto capped = frame_legend(*tree, r);
  ASSERT_TRUE(capped.has_value());  // the crop box caps by default: the legend says what the caps show
  EXPECT_TRUE(capped->caps);
  EXPECT_EQ(capped->cap_map, iso::Colormap::grey);
  EXPECT_EQ(capped->cap_lo, tree->value_range()[0]);
  EXPECT_EQ(capped->cap_hi, tree->value_range()[1]);

  iso::FrameRequest v;
  v.color.by = iso::ColorBy::value;
  const auto byvalue = frame_legend(*tree, v);
  ASSERT_TRUE(byvalue.has_value());
  EXPECT_FALSE(byvalue->caps);
  EXPECT_EQ(byvalue->lo, tree->value_range()[0]);  // auto range: the dataset's values
  EXPECT_EQ(byvalue->hi, tree->value_range()[1]);
  v.color.by = iso::ColorBy::mean_curvature;
  v.color.map = iso::Colormap::coolwarm;
  const auto curv = frame_legend(*tree, v);
  ASSERT_TRUE(curv.has_value());
  const double k = 0.25 / std::min({tree->spacing()[0], tree->spacing()[1], tree->spacing()[2]});
  EXPECT_DOUBLE_EQ(curv->hi, k);  // ±1/(4 · finest spacing)
  EXPECT_DOUBLE_EQ(curv->lo, -k);
  EXPECT_EQ(curv->map, iso::Colormap::coolwarm);
}

TEST(ProtoSerializeLookInside, LegendOfTheSecondDatasetIsItsRange) {
  iso::BuildOptions b;
  b.degree = 2;
  const auto sphere = iso::RenderTree::build(iso::make_synthetic("sphere", 12), b);
  const auto ramp = iso::RenderTree::build(iso::make_synthetic("ramp", 12), b);
  iso::FrameRequest r;
  r.color.by = iso::ColorBy::second_dataset;
  r.second_tree = ramp;
  const auto g = frame_legend(*sphere, r);
  ASSERT_TRUE(g.has_value());
  // The auto range is the second field's, not the frame's own dataset's (a dose's Gy, not the CT's HU).
  EXPECT_EQ(g->lo, ramp->value_range()[0]);
  EXPECT_EQ(g->hi, ramp->value_range()[1]);
  EXPECT_NE(g->hi, sphere->value_range()[1]);
  FrameHeader h = sample_header();
  h.legend = g;
  const json j = json::parse(frame_header_json(h));
  EXPECT_EQ(j["legend"]["by"], "second_dataset");
  const json by = schema("common")["$defs"]["legend"]["properties"]["by"]["enum"];
  EXPECT_NE(std::find(by.begin(), by.end(), json("second_dataset")), by.end()) << "the legend schema's by lacks it";
  EXPECT_EQ(parse_frame_header(frame_header_json(h)).legend->by, iso::ColorBy::second_dataset);
}

TEST(ProtoSerializeLookInside, PickCarriesCapAndCurvature) {
  PickResult p;
  p.id = 9;
  p.hit = true;
  p.surface = -1;
  p.cap = true;
  const json cap = json::parse(pick_json(p));
  EXPECT_EQ(cap["cap"], true);
  EXPECT_EQ(cap["surface"], -1);
  EXPECT_FALSE(cap.contains("mean_curvature"));
  EXPECT_FALSE(cap.contains("gaussian_curvature"));
  expect_matches_schema(cap, "server/pick");
  p.cap = false;
  p.surface = 0;
  p.has_curvature = true;
  p.mean_curvature = 0.125;
  p.gaussian_curvature = std::numeric_limits<double>::quiet_NaN();
  const json curved = json::parse(pick_json(p));
  EXPECT_EQ(curved["cap"], false);
  EXPECT_EQ(curved["mean_curvature"], 0.125);
  EXPECT_TRUE(curved["gaussian_curvature"].is_number());  // finite on the wire
  expect_matches_schema(curved, "server/pick");
  EXPECT_FALSE(curved.contains("second_value"));  // no second dataset named
  p.has_second = true;
  p.second_value = 17.25;
  const json second = json::parse(pick_json(p));
  EXPECT_EQ(second["second_value"], 17.25);
  expect_matches_schema(second, "server/pick");
  p.hit = false;
  EXPECT_FALSE(json::parse(pick_json(p)).contains("cap"));  // a miss says only that
  EXPECT_FALSE(json::parse(pick_json(p)).contains("second_value"));
}

// ---- Level of detail: the frame header's lod ----

namespace {
iso::LodErrorStats some_lod_stats() {
  iso::LodErrorStats s;
  s.bins[0] = 900;  // exact
  s.bins[8] = 95;   // (0.25, 0.5] px
  s.bins[9] = 5;    // (0.5, 1] px: the worst 0.5 %, up to max_px
  s.level_pixels = {700, 250, 50, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0};
  s.max_px = 0.75;
  return s;
}
}  // namespace

TEST(ProtoSerializeLod, FrameLodBoundsLevelZeroAndFiniteBudgetsOnly) {
  const iso::LodErrorStats stats = some_lod_stats();
  iso::FrameRequest r;
  r.level = iso::kAutoLevel;
  r.lod_pixels = 1.0;
  const LodReport bounded = frame_lod(r, stats, 3);
  EXPECT_TRUE(bounded.bounded);
  EXPECT_EQ(bounded.max_px, 0.75);
  EXPECT_EQ(bounded.p99_px, 0.5);  // 995 of 1000 hit pixels are within bin 8, whose edge is 0.5 px
  EXPECT_EQ(bounded.levels, (std::vector<std::uint64_t>{700, 250, 50}));  // the tree's 3 levels, not 16
  r.lod_pixels = HUGE_VAL;  // "fastest"
  const LodReport fastest = frame_lod(r, stats, 3);
  EXPECT_FALSE(fastest.bounded);
  EXPECT_EQ(fastest.levels.size(), 3u);
  r.level = 0;  // exact, whatever the budget says
  const LodReport exact = frame_lod(r, stats, 3);
  EXPECT_TRUE(exact.bounded);
  EXPECT_EQ(exact.max_px, 0.0);
  EXPECT_EQ(exact.p99_px, 0.0);
  r.level = 2;  // a fixed coarser level: counted, not measured
  r.lod_pixels = 0.5;
  EXPECT_FALSE(frame_lod(r, stats, 3).bounded);
  EXPECT_EQ(frame_lod(r, stats, 40).levels.size(), static_cast<std::size_t>(iso::LodErrorStats::kLevels));
}

TEST(ProtoSerializeLod, LodIsWrittenWithEveryKeyNullWhenUnboundedAndReadBack) {
  FrameHeader h = sample_header();
  EXPECT_FALSE(json::parse(frame_header_json(h)).contains("lod"));
  LodReport r;
  r.bounded = true;
  r.max_px = 0.37;
  r.p99_px = 0.25;
  r.levels = {51020, 3310, 12};
  h.lod = r;
  const json j = json::parse(frame_header_json(h));
  ASSERT_TRUE(j.contains("lod"));
  EXPECT_EQ(j["lod"], json::parse(R"({"max_px":0.37,"p99_px":0.25,"levels":[51020,3310,12],"bounded":true})"));
  expect_matches_schema(j, "server/frame");
  const json ls = schema("common")["$defs"]["lod"];
  for (const auto& k : ls["required"]) EXPECT_TRUE(j["lod"].contains(k.get<std::string>())) << k;
  for (const auto& [k, v] : j["lod"].items()) EXPECT_TRUE(ls["properties"].contains(k)) << k;
  const FrameHeader back = parse_frame_header(frame_header_json(h));
  ASSERT_TRUE(back.lod.has_value());
  EXPECT_TRUE(back.lod->bounded);
  EXPECT_EQ(back.lod->max_px, 0.37);
  EXPECT_EQ(back.lod->p99_px, 0.25);
  EXPECT_EQ(back.lod->levels, r.levels);

  // No bound: null, never 0 (which would read as exact) and never a made-up number.
  h.lod->bounded = false;
  const json u = json::parse(frame_header_json(h))["lod"];
  EXPECT_TRUE(u["max_px"].is_null());
  EXPECT_TRUE(u["p99_px"].is_null());
  EXPECT_EQ(u["bounded"], false);
  EXPECT_EQ(u["levels"].size(), 3u);
  EXPECT_FALSE(parse_frame_header(frame_header_json(h)).lod->bounded);

  // A malformed lod is refused naming its key.
  auto field_of = [](const json& bad) {
    try {
      parse_frame_header(bad.dump());
    } catch (const ProtocolError& e) {
      return e.field;
    }
    return std::string("<read>");
  };
  json bad = j;
  bad["lod"]["max_px"] = nullptr;  // bounded with no number
  EXPECT_EQ(field_of(bad), "lod.max_px");
  bad = j;
  bad["lod"].erase("bounded");
  EXPECT_EQ(field_of(bad), "lod.bounded");
  bad = j;
  bad["lod"]["levels"] = json::array({1, -2});
  EXPECT_EQ(field_of(bad), "lod.levels");
}
