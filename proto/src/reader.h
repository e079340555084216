#pragma once
// The reader of client messages shared by the parser's files (parse.cpp, parse_look_inside.cpp): the message's id
// once read, and typed accessors that throw a ProtocolError naming the field's JSON path. Internal to iso_proto.
#include <cmath>
#include <initializer_list>
#include <limits>
#include <string>

#include <nlohmann/json.hpp>

#include "iso/proto/messages.h"

namespace iso::proto::detail {

using json = nlohmann::json;

/// The context of one message: its id once read, and helpers that throw with it.
struct Reader {
  const Limits& limits;
  std::optional<std::int64_t> id;

  [[noreturn]] void fail(const std::string& field, const std::string& message,
                         ErrorCode code = ErrorCode::bad_request) const {
    throw ProtocolError(code, field, field.empty() ? message : field + ": " + message, id);
  }

  static const json* find(const json& o, const char* key) {
    auto it = o.find(key);
    return it == o.end() ? nullptr : &*it;
  }
  /// Refuses any key of object `o` (at `path`) that is not in `keys`, naming it: for objects where a misspelt
  /// key would silently mean its default (protocol.md "Looking inside").
  void only_keys(const json& o, const std::string& path, std::initializer_list<const char*> keys) const {
    for (auto it = o.begin(); it != o.end(); ++it) {
      bool known = false;
      std::string names;
      for (const char* k : keys) {
        known = known || it.key() == k;
        names += names.empty() ? "" : ", ";
        names += k;
      }
      if (!known) fail(path + "." + it.key(), "is not a field of " + path + " (" + names + ")");
    }
  }

  double number(const json& v, const std::string& path) const {
    if (!v.is_number()) fail(path, "must be a number");
    const double d = v.get<double>();
    if (!std::isfinite(d)) fail(path, "must be a finite number");
    return d;
  }
  /// A number with no fractional part (800 or 800.0), in [lo, hi]; above hi it fails with `over`.
  std::int64_t integer(const json& v, const std::string& path, std::int64_t lo, std::int64_t hi,
                       ErrorCode over = ErrorCode::bad_request) const {
    if (!v.is_number()) fail(path, "must be an integer");
    std::int64_t n = 0;
    bool above = false;
    if (v.is_number_unsigned()) {
      const auto u = v.get<std::uint64_t>();
      above = u > static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max());
      n = above ? 0 : static_cast<std::int64_t>(u);
    } else if (v.is_number_integer()) {
      n = v.get<std::int64_t>();
    } else {
      const double d = v.get<double>();
      if (!std::isfinite(d) || std::floor(d) != d) fail(path, "must be an integer");
      if (d >= 9.2e18) above = true;
      else if (d <= -9.2e18) fail(path, "must be at least " + std::to_string(lo));
      else n = static_cast<std::int64_t>(d);
    }
    if (above || n > hi) fail(path, "must be at most " + std::to_string(hi), over);
    if (n < lo) fail(path, "must be at least " + std::to_string(lo));
    return n;
  }
  double number_in(const json& v, const std::string& path, double lo, double hi, bool lo_open, bool hi_open) const {
    const double d = number(v, path);
    const bool ok = (lo_open ? d > lo : d >= lo) && (hi_open ? d < hi : d <= hi);
    if (!ok)
      fail(path, "must be in " + std::string(lo_open ? "(" : "[") + fmt(lo) + ", " + fmt(hi) + (hi_open ? ")" : "]"));
    return d;
  }
  std::string string(const json& v, const std::string& path) const {
    if (!v.is_string()) fail(path, "must be a string");
    return v.get<std::string>();
  }
  bool boolean(const json& v, const std::string& path) const {
    if (!v.is_boolean()) fail(path, "must be true or false");
    return v.get<bool>();
  }
  Vec3<double> vec3(const json& v, const std::string& path, double lo = -std::numeric_limits<double>::infinity(),
                    double hi = std::numeric_limits<double>::infinity()) const {
    if (!v.is_array() || v.size() != 3) fail(path, "must be an array of 3 numbers");
    double c[3];
    for (std::size_t i = 0; i < 3; ++i) {
      const std::string p = path + "[" + std::to_string(i) + "]";
      c[i] = number(v[i], p);
      if (c[i] < lo || c[i] > hi) fail(p, "must be in [" + fmt(lo) + ", " + fmt(hi) + "]");
    }
    return {c[0], c[1], c[2]};
  }
  static std::string fmt(double d) {
    if (d == std::floor(d) && std::abs(d) < 1e15) return std::to_string(static_cast<long long>(d));
    return json(d).dump();
  }
};

/// The render request's clip planes, crop box, inside side and colouring (protocol.md "Looking inside"); called
/// by read_render once `degree` is read (curvature needs degree 2 or 3).
void read_look_inside(const json& o, Reader& r, RenderRequest& q);

}  // namespace iso::proto::detail
