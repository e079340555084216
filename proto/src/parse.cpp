// Parsing and validating client messages (protocol.md "Client messages"). Every failure is a ProtocolError
// naming the JSON path of the offending field and carrying the request's id once it could be read.
#include <cmath>
#include <limits>

#include <nlohmann/json.hpp>

#include "iso/proto/messages.h"
#include "reader.h"

namespace iso::proto {
namespace {

using detail::json;
using detail::Reader;

/// Follows the JSON path of the value being parsed; used only when the DOM parse failed on a number too large
/// for a double (nlohmann's out_of_range.406), to name the field, and to recover a top-level "id" read before it.
class PathTracker : public nlohmann::json_sax<json> {
 public:
  std::string failed_path;
  std::optional<std::int64_t> id;

  bool null() override { return value(); }
  bool boolean(bool) override { return value(); }
  bool number_integer(number_integer_t v) override {
    if (top_key_is_id() && v >= 0) id = v;
    return value();
  }
  bool number_unsigned(number_unsigned_t v) override {
    if (top_key_is_id() && v <= static_cast<number_unsigned_t>(std::numeric_limits<std::int64_t>::max()))
      id = static_cast<std::int64_t>(v);
    return value();
  }
  bool number_float(number_float_t, const string_t&) override { return value(); }
  bool string(string_t&) override { return value(); }
  bool binary(binary_t&) override { return value(); }
  bool start_object(std::size_t) override { return open(false); }
  bool end_object() override { return close(); }
  bool start_array(std::size_t) override { return open(true); }
  bool end_array() override { return close(); }
  bool key(string_t& k) override {
    if (!stack_.empty()) stack_.back().key = k;
    return true;
  }
  bool parse_error(std::size_t, const std::string&, const nlohmann::detail::exception&) override {
    failed_path = path();
    return false;
  }

 private:
  struct Level {
    bool array = false;
    std::size_t next = 0;
    std::string key;
  };
  std::vector<Level> stack_;

  bool top_key_is_id() const { return stack_.size() == 1 && !stack_[0].array && stack_[0].key == "id"; }
  bool value() {
    if (!stack_.empty() && stack_.back().array) ++stack_.back().next;
    return true;
  }
  bool open(bool array) {
    if (!stack_.empty() && stack_.back().array) ++stack_.back().next;
    stack_.push_back(Level{array, 0, {}});
    return true;
  }
  bool close() {
    stack_.pop_back();
    return true;
  }
  /// The path of the value about to be read.
  std::string path() const {
    std::string p;
    for (std::size_t i = 0; i < stack_.size(); ++i) {
      const Level& l = stack_[i];
      if (l.array) {
        // The innermost array's next value is about to be read; an outer one's current value was counted.
        p += '[';
        p += std::to_string(i + 1 == stack_.size() ? l.next : l.next - 1);
        p += ']';
      } else if (!l.key.empty()) {
        if (!p.empty()) p += '.';
        p.append(l.key);
      }
    }
    return p;
  }
};

json parse_object(std::string_view text, const Limits& limits) {
  if (text.size() > limits.max_message_bytes)
    throw ProtocolError(ErrorCode::too_large, "",
                        "message of " + std::to_string(text.size()) + " bytes is over the limit of " +
                            std::to_string(limits.max_message_bytes));
  json j;
  try {
    j = json::parse(text);
  } catch (const json::out_of_range&) {
    // Valid JSON syntax, but a number beyond the double range (1e400): the field is wrong, not the JSON.
    PathTracker tracker;
    json::sax_parse(text, &tracker);
    throw ProtocolError(ErrorCode::bad_request, tracker.failed_path,
                        (tracker.failed_path.empty() ? std::string("a number") : tracker.failed_path) +
                            " is not a finite number",
                        tracker.id);
  } catch (const json::exception& e) {
    throw ProtocolError(ErrorCode::bad_json, "", std::string("not valid JSON: ") + e.what());
  }
  if (!j.is_object()) throw ProtocolError(ErrorCode::bad_json, "", "a message must be a JSON object");
  return j;
}

std::optional<std::int64_t> read_id(const json& o, Reader& r) {
  const json* v = Reader::find(o, "id");
  if (!v) return std::int64_t{0};
  return r.integer(*v, "id", 0, std::numeric_limits<std::int64_t>::max());
}

void read_camera(const json& o, Reader& r, Camera& cam) {
  const json* c = Reader::find(o, "camera");
  if (!c) r.fail("camera", "is required");
  if (!c->is_object()) r.fail("camera", "must be an object");
  const json* eye = Reader::find(*c, "eye");
  const json* target = Reader::find(*c, "target");
  if (!eye) r.fail("camera.eye", "is required");
  if (!target) r.fail("camera.target", "is required");
  cam.eye = r.vec3(*eye, "camera.eye");
  cam.target = r.vec3(*target, "camera.target");
  cam.up = {0, 0, 1};
  if (const json* v = Reader::find(*c, "up")) cam.up = r.vec3(*v, "camera.up");
  cam.fovy_deg = 40.0;
  if (const json* v = Reader::find(*c, "fovy")) cam.fovy_deg = r.number_in(*v, "camera.fovy", 0, 180, true, true);
  cam.orthographic = false;
  if (const json* v = Reader::find(*c, "projection")) {
    const std::string p = r.string(*v, "camera.projection");
    if (p == "orthographic") cam.orthographic = true;
    else if (p != "perspective") r.fail("camera.projection", "must be \"perspective\" or \"orthographic\"");
  }
  if (cam.orthographic) {
    const json* h = Reader::find(*c, "height");
    if (!h) r.fail("camera.height", "is required for an orthographic camera");
    cam.ortho_height = r.number_in(*h, "camera.height", 0, std::numeric_limits<double>::max(), true, false);
  }
  // The frame must be well defined: the same tests as iso::validate_request, which needs a tree.
  const Vec3<double> f = cam.target - cam.eye;
  const double lf = length(f), lu = length(cam.up);
  if (!std::isfinite(lf) || !std::isfinite(lu)) r.fail("camera", "eye, target and up are too large");
  if (!(lf > 0)) r.fail("camera", "eye and target coincide");
  if (!(lu > 0)) r.fail("camera", "up is the zero vector");
  if (!(length(cross(f * (1.0 / lf), cam.up * (1.0 / lu))) >= 1e-9))
    r.fail("camera", "up is parallel to the view direction (target - eye)");
}

void read_isos(const json& o, Reader& r, std::vector<IsoSurface>& isos) {
  isos.clear();
  const json* v = Reader::find(o, "iso");
  if (!v) return;
  if (!v->is_array()) r.fail("iso", "must be an array of {\"value\", \"color\", \"opacity\"} objects");
  if (v->size() > static_cast<std::size_t>(r.limits.max_isosurfaces))
    r.fail("iso", "at most " + std::to_string(r.limits.max_isosurfaces) + " isosurfaces, not " +
                      std::to_string(v->size()));
  for (std::size_t i = 0; i < v->size(); ++i) {
    const std::string p = "iso[" + std::to_string(i) + "]";
    const json& e = (*v)[i];
    if (!e.is_object()) r.fail(p, "must be an object {\"value\", \"color\", \"opacity\"}");
    IsoSurface s;
    const json* value = Reader::find(e, "value");
    if (!value) r.fail(p + ".value", "is required");
    s.value = r.number(*value, p + ".value");
    if (const json* c = Reader::find(e, "color")) {
      const Vec3<double> col = r.vec3(*c, p + ".color", 0.0, 1.0);
      s.color = {col.x, col.y, col.z};
    }
    if (const json* a = Reader::find(e, "opacity")) s.opacity = r.number_in(*a, p + ".opacity", 0, 1, false, false);
    isos.push_back(s);
  }
}

/// The fields of a render request, shared by the WebSocket message and the HTTP bodies.
RenderRequest read_render(const json& o, Reader& r, bool http, bool dataset_required) {
  RenderRequest q;
  q.id = r.id.value_or(0);
  if (const json* v = Reader::find(o, "dataset")) {
    q.dataset = r.string(*v, "dataset");
    if (!is_valid_dataset_name(q.dataset))
      r.fail("dataset", "must be 1..64 characters of A-Z a-z 0-9 _ . - (not starting with '.', no '..')");
  } else if (dataset_required) {
    r.fail("dataset", "is required (in the body, or in the URL: /api/render?dataset=NAME)");
  }
  FrameRequest& f = q.frame;
  read_camera(o, r, f.camera);
  const Limits& L = r.limits;
  f.camera.width = 800;
  f.camera.height = 600;
  if (const json* v = Reader::find(o, "width"))
    f.camera.width = static_cast<int>(r.integer(*v, "width", 1, L.max_image_side, ErrorCode::too_large));
  if (const json* v = Reader::find(o, "height"))
    f.camera.height = static_cast<int>(r.integer(*v, "height", 1, L.max_image_side, ErrorCode::too_large));
  if (static_cast<std::int64_t>(f.camera.width) * f.camera.height > L.max_image_pixels)
    r.fail("width",
           std::to_string(f.camera.width) + "x" + std::to_string(f.camera.height) + " is over " +
               std::to_string(L.max_image_pixels) + " pixels",
           ErrorCode::too_large);
  read_isos(o, r, f.isos);
  if (const json* v = Reader::find(o, "quality")) {
    const std::string s = r.string(*v, "quality");
    if (s == "interactive") q.quality = Quality::interactive;
    else if (s == "still") q.quality = Quality::still;
    else r.fail("quality", "must be \"still\" or \"interactive\"");
  }
  if (const json* v = Reader::find(o, "jpeg_quality")) q.jpeg_quality = static_cast<int>(r.integer(*v, "jpeg_quality", 1, 100));
  f.level = kAutoLevel;
  if (const json* v = Reader::find(o, "level")) {
    if (v->is_string()) {
      if (v->get<std::string>() != "auto") r.fail("level", "must be \"auto\" or an integer level");
    } else {
      f.level = static_cast<int>(r.integer(*v, "level", 0, L.max_level));
    }
  }
  if (const json* v = Reader::find(o, "degree")) q.degree = static_cast<int>(r.integer(*v, "degree", 1, 3));
  if (const json* v = Reader::find(o, "roots")) {
    try {
      f.roots = parse_root_method(r.string(*v, "roots"));
    } catch (const std::invalid_argument& e) {
      r.fail("roots", e.what());
    }
  }
  if (const json* v = Reader::find(o, "precision")) {
    try {
      f.precision = parse_precision(r.string(*v, "precision"));
    } catch (const std::invalid_argument& e) {
      r.fail("precision", e.what());
    }
  }
  if (const json* v = Reader::find(o, "culling")) f.culling = r.boolean(*v, "culling");
  if (const json* v = Reader::find(o, "lod_bias")) f.lod_bias = r.number_in(*v, "lod_bias", 0, 100, true, false);
  // The auto level's error budget: JSON has no infinity, so "no bound" is the string "fastest".
  if (const json* v = Reader::find(o, "lod_pixels")) {
    if (v->is_string()) {
      if (v->get<std::string>() != "fastest")
        r.fail("lod_pixels", "must be a number in (0, 64] (pixels) or \"fastest\" (no error bound)");
      f.lod_pixels = HUGE_VAL;
    } else {
      if (!v->is_number()) r.fail("lod_pixels", "must be a number in (0, 64] (pixels) or \"fastest\" (no error bound)");
      f.lod_pixels = r.number_in(*v, "lod_pixels", 0, kMaxLodPixels, true, false);
    }
  }
  if (const json* v = Reader::find(o, "march_step")) {
    f.march_step_voxels = r.number_in(*v, "march_step", 0, kMaxMarchStepVoxels, true, false);
    if (f.march_step_voxels < kMinServedMarchStepVoxels)
      r.fail("march_step", "must be at least 1/64 voxel (0.015625): finer steps cost more than any picture needs",
             ErrorCode::too_large);
  }
  if (const json* v = Reader::find(o, "output")) {
    const std::string s = r.string(*v, "output");
    if (s == "depth" && http) q.output = Output::depth;
    else if (s != "jpeg") r.fail("output", http ? "must be \"jpeg\" or \"depth\"" : "must be \"jpeg\" (depth is HTTP only)");
  }
  detail::read_look_inside(o, r, q);
  return q;
}

void read_xy(const json& o, Reader& r, int& x, int& y, int w, int h) {
  const json* xv = Reader::find(o, "x");
  const json* yv = Reader::find(o, "y");
  if (!xv) r.fail("x", "is required");
  if (!yv) r.fail("y", "is required");
  x = static_cast<int>(r.integer(*xv, "x", 0, w - 1));
  y = static_cast<int>(r.integer(*yv, "y", 0, h - 1));
}

/// An HTTP body may carry `type`, but only the endpoint's own.
void check_http_type(const json& o, Reader& r, const char* expected) {
  if (const json* t = Reader::find(o, "type"))
    if (r.string(*t, "type") != expected) r.fail("type", std::string("must be \"") + expected + "\" here, or left out");
}

}  // namespace

ClientMessage parse_client_message(std::string_view text, const Limits& limits) {
  const json o = parse_object(text, limits);
  Reader r{limits, {}};
  r.id = read_id(o, r);
  ClientMessage m;
  m.id = *r.id;
  const json* t = Reader::find(o, "type");
  if (!t) r.fail("type", "is required");
  const std::string type = r.string(*t, "type");
  if (type == "hello") m.type = MessageType::hello;
  else if (type == "datasets") m.type = MessageType::datasets;
  else if (type == "stats") m.type = MessageType::stats;
  else if (type == "cancel") m.type = MessageType::cancel;
  else if (type == "render") {
    m.type = MessageType::render;
    m.render = read_render(o, r, false, false);
  } else if (type == "pick") {
    m.type = MessageType::pick;
    m.pick.id = m.id;
    read_xy(o, r, m.pick.x, m.pick.y, limits.max_image_side, limits.max_image_side);
  } else {
    r.fail("type", "unknown message type \"" + type + "\" (hello, datasets, render, pick, stats, cancel)");
  }
  return m;
}

RenderRequest parse_render_body(std::string_view body, const Limits& limits, bool dataset_in_url) {
  const json o = parse_object(body, limits);
  Reader r{limits, {}};
  r.id = read_id(o, r);
  check_http_type(o, r, "render");
  return read_render(o, r, true, !dataset_in_url);
}

HttpPick parse_pick_body(std::string_view body, const Limits& limits, bool dataset_in_url) {
  const json o = parse_object(body, limits);
  Reader r{limits, {}};
  r.id = read_id(o, r);
  check_http_type(o, r, "pick");
  HttpPick p;
  p.render = read_render(o, r, true, !dataset_in_url);
  if (p.render.output != Output::jpeg) r.fail("output", "a pick has no output");
  read_xy(o, r, p.x, p.y, p.render.frame.camera.width, p.render.frame.camera.height);
  return p;
}

}  // namespace iso::proto
