#pragma once
// Small helpers the service's translation units share (service.cpp, service_http.cpp, service_access.cpp):
// JSON and error responses, a target's path, the token cookie.
#include <map>
#include <optional>
#include <string>
#include <string_view>

#include "iso/proto/messages.h"
#include "iso/server/service.h"

namespace iso::server::detail {

inline HttpResponse json_response(int status, std::string body) {
  HttpResponse r;
  r.status = status;
  r.body = std::move(body);
  return r;
}

inline HttpResponse error_response(proto::ErrorCode code, const std::string& message, const std::string& field = {}) {
  return json_response(proto::http_status(code), proto::http_error_json(code, message, field));
}

/// 429 `busy` for an address that tried too many wrong `what` (tokens, admin tokens), with Retry-After.
inline HttpResponse throttled_response(const std::string& what, int wait_s) {
  HttpResponse r = error_response(proto::ErrorCode::busy, "too many wrong " + what + " from this address; retry in " +
                                                              std::to_string(wait_s) + " s");
  r.headers.emplace_back("Retry-After", std::to_string(wait_s));
  return r;
}

inline std::string target_path(std::string_view target) {
  const auto q = target.find('?');
  return std::string(target.substr(0, q));
}

inline constexpr const char* kTokenCookie = "isowave_token";

/// The value of cookie `name` in a Cookie header ("a=1; isowave_token=x").
inline std::optional<std::string> cookie_value(const std::map<std::string, std::string>& headers, std::string_view name) {
  auto it = headers.find("cookie");
  if (it == headers.end()) return std::nullopt;
  std::string_view rest = it->second;
  while (!rest.empty()) {
    const auto semi = rest.find(';');
    std::string_view item = rest.substr(0, semi);
    rest = semi == std::string_view::npos ? std::string_view() : rest.substr(semi + 1);
    while (!item.empty() && item.front() == ' ') item.remove_prefix(1);
    const auto eq = item.find('=');
    if (eq != std::string_view::npos && item.substr(0, eq) == name) return std::string(item.substr(eq + 1));
  }
  return std::nullopt;
}

}  // namespace iso::server::detail
