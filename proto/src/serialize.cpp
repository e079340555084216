// Serializing server messages (protocol.md "Server messages"). Only finite numbers are written: nlohmann
// writes NaN and infinity as null, so every double goes through finite() first.
#include <cmath>
#include <stdexcept>

#include <nlohmann/json.hpp>

#include "iso/proto/messages.h"

namespace iso::proto {
namespace {

using json = nlohmann::json;

/// A non-finite value would be a server bug; it is sent as 0 rather than as null.
double finite(double v) { return std::isfinite(v) ? v : 0.0; }
json finite3(const std::array<double, 3>& v) { return json::array({finite(v[0]), finite(v[1]), finite(v[2])}); }

/// Strings that came from a client (a dataset name, an echoed value) may hold invalid UTF-8; replace it.
std::string dump(const json& j) { return j.dump(-1, ' ', false, json::error_handler_t::replace); }

json limits_json(const Limits& l) {
  return json{{"max_message_bytes", l.max_message_bytes},
              {"max_image_side", l.max_image_side},
              {"max_image_pixels", l.max_image_pixels},
              {"max_isosurfaces", l.max_isosurfaces},
              {"max_level", l.max_level}};
}

[[noreturn]] void bad_header(const std::string& field, const std::string& message) {
  throw ProtocolError(ErrorCode::bad_request, field, "frame header: " + field + " " + message);
}

json range_json(double lo, double hi) { return json::array({finite(lo), finite(hi)}); }

/// The header's "legend" (protocol.md "Looking inside"): every key always present.
json legend_json(const ColorLegend& g) {
  return json{{"by", to_string(g.by)},      {"colormap", to_string(g.map)},          {"range", range_json(g.lo, g.hi)},
              {"caps", g.caps},             {"cap_colormap", to_string(g.cap_map)}, {"cap_range", range_json(g.cap_lo, g.cap_hi)}};
}

ColorLegend parse_legend(const json& j) {
  if (!j.is_object()) bad_header("legend", "is not an object");
  ColorLegend g;
  auto name = [&](const char* key) {
    auto it = j.find(key);
    if (it == j.end() || !it->is_string()) bad_header(std::string("legend.") + key, "is not a string");
    return it->get<std::string>();
  };
  auto range = [&](const char* key, double& lo, double& hi) {
    auto it = j.find(key);
    if (it == j.end() || !it->is_array() || it->size() != 2 || !(*it)[0].is_number() || !(*it)[1].is_number())
      bad_header(std::string("legend.") + key, "is not [low, high]");
    lo = (*it)[0].get<double>();
    hi = (*it)[1].get<double>();
  };
  try {
    g.by = parse_color_by(name("by"));
    g.map = parse_colormap(name("colormap"));
    g.cap_map = parse_colormap(name("cap_colormap"));
  } catch (const std::invalid_argument& e) {
    bad_header("legend", e.what());
  }
  range("range", g.lo, g.hi);
  range("cap_range", g.cap_lo, g.cap_hi);
  auto caps = j.find("caps");
  if (caps == j.end() || !caps->is_boolean()) bad_header("legend.caps", "is not true or false");
  g.caps = caps->get<bool>();
  return g;
}

/// The header's "lod": the error in pixels against level 0, null where the frame has no bound.
json lod_json(const LodReport& r) {
  json j{{"max_px", nullptr}, {"p99_px", nullptr}, {"levels", r.levels}, {"bounded", r.bounded}};
  if (r.bounded) {
    j["max_px"] = finite(r.max_px);
    j["p99_px"] = finite(r.p99_px);
  }
  return j;
}

LodReport parse_lod(const json& j) {
  if (!j.is_object()) bad_header("lod", "is not an object");
  LodReport r;
  auto bounded = j.find("bounded");
  if (bounded == j.end() || !bounded->is_boolean()) bad_header("lod.bounded", "is not true or false");
  r.bounded = bounded->get<bool>();
  for (const char* key : {"max_px", "p99_px"}) {
    auto it = j.find(key);
    if (it == j.end()) bad_header(std::string("lod.") + key, "is missing");
    if (r.bounded ? !it->is_number() : !it->is_null())
      bad_header(std::string("lod.") + key, r.bounded ? "is not a number" : "is not null (the frame has no bound)");
    if (r.bounded) (std::string(key) == "max_px" ? r.max_px : r.p99_px) = it->get<double>();
  }
  auto levels = j.find("levels");
  if (levels == j.end() || !levels->is_array()) bad_header("lod.levels", "is not an array");
  for (const json& n : *levels) {
    if (!n.is_number_unsigned()) bad_header("lod.levels", "holds something else than pixel counts");
    r.levels.push_back(n.get<std::uint64_t>());
  }
  return r;
}

}  // namespace

std::string frame_header_json(const FrameHeader& h) {
  json j{{"type", "frame"},
         {"id", h.id},
         {"dataset", h.dataset},
         {"width", h.width},
         {"height", h.height},
         {"request_width", h.request_width},
         {"request_height", h.request_height},
         {"ratio", finite(h.ratio)},
         {"quality", to_string(h.quality)},
         {"degree", h.degree},
         {"level", h.level_min},
         {"level_min", h.level_min},
         {"level_max", h.level_max},
         {"render_ms", finite(h.render_ms)},
         {"encode_ms", finite(h.encode_ms)},
         {"queue_ms", finite(h.queue_ms)},
         {"hit_pixels", h.hit_pixels},
         {"bytes", h.bytes},
         {"jpeg_quality", h.jpeg_quality},
         {"detail", h.detail}};
  if (!h.instance.empty()) j["instance"] = h.instance;
  if (h.legend) j["legend"] = legend_json(*h.legend);
  if (h.lod) j["lod"] = lod_json(*h.lod);
  return dump(j);
}

FrameHeader parse_frame_header(std::string_view text) {
  json j;
  try {
    j = json::parse(text);
  } catch (const json::exception& e) {
    throw ProtocolError(ErrorCode::bad_request, "", std::string("frame header is not JSON: ") + e.what());
  }
  if (!j.is_object()) bad_header("", "is not an object");
  if (j.value("type", std::string()) != "frame") bad_header("type", "is not \"frame\"");
  FrameHeader h;
  auto num = [&](const char* key, auto& out, bool required) {
    auto it = j.find(key);
    if (it == j.end()) {
      if (required) bad_header(key, "is missing");
      return;
    }
    if (!it->is_number()) bad_header(key, "is not a number");
    out = it->get<std::remove_reference_t<decltype(out)>>();
  };
  num("id", h.id, true);
  num("width", h.width, true);
  num("height", h.height, true);
  num("request_width", h.request_width, false);
  num("request_height", h.request_height, false);
  num("ratio", h.ratio, false);
  num("degree", h.degree, false);
  num("level_min", h.level_min, false);
  num("level_max", h.level_max, false);
  num("render_ms", h.render_ms, false);
  num("encode_ms", h.encode_ms, false);
  num("queue_ms", h.queue_ms, false);
  num("hit_pixels", h.hit_pixels, false);
  num("bytes", h.bytes, false);
  num("jpeg_quality", h.jpeg_quality, false);
  if (auto it = j.find("dataset"); it != j.end() && it->is_string()) h.dataset = it->get<std::string>();
  if (auto it = j.find("instance"); it != j.end() && it->is_string()) h.instance = it->get<std::string>();
  if (auto it = j.find("detail"); it != j.end() && it->is_string()) h.detail = it->get<std::string>();
  if (auto it = j.find("legend"); it != j.end()) h.legend = parse_legend(*it);
  if (auto it = j.find("lod"); it != j.end()) h.lod = parse_lod(*it);
  if (auto it = j.find("quality"); it != j.end())
    h.quality = (it->is_string() && *it == "interactive") ? Quality::interactive : Quality::still;
  return h;
}

std::string error_json(ErrorCode code, std::string_view message, std::optional<std::int64_t> id,
                       std::string_view field) {
  json j{{"type", "error"}};
  if (id) j["id"] = *id;
  j["code"] = to_string(code);
  if (!field.empty()) j["field"] = std::string(field);
  j["message"] = std::string(message);
  return dump(j);
}

std::string http_error_json(ErrorCode code, std::string_view message, std::string_view field) {
  json e{{"code", to_string(code)}, {"message", std::string(message)}};
  if (!field.empty()) e["field"] = std::string(field);
  return dump(json{{"error", e}});
}

std::string hello_json(const ServerInfo& info, std::int64_t id) {
  json j{{"type", "hello"},
         {"id", id},
         {"protocol", kProtocolVersion},
         {"name", info.name},
         {"instance", info.instance},
         {"version", info.version},
         {"backends", info.backends},
         {"limits", limits_json(info.limits)},
         {"interactive_budget_ms", info.interactive_budget_ms},
         {"still_delay_ms", info.still_delay_ms},
         {"uploads", {{"enabled", info.uploads_enabled}, {"max_bytes", info.uploads_enabled ? info.max_upload_bytes : 0}}}};
  return dump(j);
}

static json dataset_object(const DatasetInfo& d) {
  json extent = json::array();
  for (int a = 0; a < 3; ++a) extent.push_back(finite((d.dims[a] > 0 ? d.dims[a] - 1 : 0) * d.spacing[a]));
  json entry{{"name", d.name},
             {"source", d.source},
             {"loaded", d.loaded},
             {"dims", d.dims},
             {"spacing", finite3(d.spacing)},
             {"extent", extent},
             {"value_range", json::array({finite(d.value_range[0]), finite(d.value_range[1])})},
             {"histogram", d.histogram},
             {"suggested_isovalue", finite(d.suggested_isovalue)},
             {"degrees_built", d.degrees_built},
             {"levels", d.levels}};
  if (!d.error.empty()) entry["error"] = d.error;
  if (!d.modality.empty()) entry["modality"] = d.modality;
  if (!d.unit.empty()) entry["unit"] = d.unit;
  if (!d.description.empty()) entry["description"] = d.description;
  if (d.orientation) {
    json axes = json::array();
    for (const auto& a : d.orientation->axes) axes.push_back(finite3(a));
    entry["orientation"] = json{{"space", "LPS"}, {"axes", std::move(axes)}, {"origin", finite3(d.orientation->origin)}};
  }
  return entry;
}

std::string dataset_json(const DatasetInfo& d) { return dump(dataset_object(d)); }

std::string datasets_json(const std::vector<DatasetInfo>& datasets, std::optional<std::int64_t> id) {
  json list = json::array();
  for (const auto& d : datasets) list.push_back(dataset_object(d));
  json j;
  if (id) {
    j["type"] = "datasets";
    j["id"] = *id;
  }
  j["datasets"] = std::move(list);
  return dump(j);
}

std::string pick_json(const PickResult& p) {
  json j{{"type", "pick"}, {"id", p.id}, {"hit", p.hit}};
  if (p.hit) {
    j["world"] = finite3(p.world);
    j["voxel"] = finite3(p.voxel);
    j["value"] = finite(p.value);
    j["normal"] = finite3(p.normal);
    j["surface"] = p.surface;
    j["depth"] = finite(p.depth);
    j["level"] = p.level;
    j["cap"] = p.cap;
    if (p.has_curvature) {
      j["mean_curvature"] = finite(p.mean_curvature);
      j["gaussian_curvature"] = finite(p.gaussian_curvature);
    }
    if (p.has_second) j["second_value"] = finite(p.second_value);
  }
  return dump(j);
}

std::string stats_json(const SessionStats& s) {
  json j{{"type", "stats"},
         {"id", s.id},
         {"frames", s.frames},
         {"dropped", s.dropped},
         {"errors", s.errors},
         {"bytes_sent", s.bytes_sent},
         {"last_render_ms", finite(s.last_render_ms)},
         {"mean_render_ms", finite(s.mean_render_ms)},
         {"interactive_ratio", finite(s.interactive_ratio)},
         {"interactive_jpeg_quality", s.interactive_jpeg_quality},
         {"sessions", s.sessions},
         {"uptime_s", finite(s.uptime_s)}};
  return dump(j);
}

const char* to_string(HealthState state) {
  switch (state) {
    case HealthState::starting: return "starting";
    case HealthState::ready: return "ready";
    case HealthState::draining: return "draining";
  }
  return "ready";
}

std::string health_json(const ServerInfo& info, const Health& health) {
  json resident = json::array();
  for (const auto& [dataset, degree] : health.resident) resident.push_back({{"dataset", dataset}, {"degree", degree}});
  json j{{"status", health.state == HealthState::ready ? "ok" : to_string(health.state)},
         {"state", to_string(health.state)},
         {"protocol", kProtocolVersion},
         {"name", info.name},
         {"instance", info.instance},
         {"version", info.version},
         {"datasets", health.dataset_count},
         {"resident", std::move(resident)},
         {"uptime_s", finite(health.uptime_s)}};
  return dump(j);
}

}  // namespace iso::proto
