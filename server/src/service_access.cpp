// Who may use the service: the token (constant-time, the wrong-token throttle per client behind trusted proxies),
// and the Host and Origin rules against other sites' pages (browser_guard.h). No Beast here.
#include <string>

#include "iso/server/browser_guard.h"
#include "iso/server/service.h"
#include "logging.h"
#include "service_detail.h"

namespace iso::server {
using namespace detail;

std::string Service::client_of(const HttpRequest& r) const {
  const auto xff = r.headers.find("x-forwarded-for");
  return client_address(r.remote_address, xff == r.headers.end() ? std::string_view() : std::string_view(xff->second),
                        trusted_proxies_);
}

Service::TokenSeen Service::bearer_seen(const HttpRequest& r, std::string_view token) {
  auto it = r.headers.find("authorization");
  if (it == r.headers.end()) return TokenSeen::none;
  constexpr std::string_view prefix = "Bearer ";
  const std::string_view value = it->second;
  return value.substr(0, prefix.size()) == prefix && constant_time_equal(value.substr(prefix.size()), token)
             ? TokenSeen::right
             : TokenSeen::wrong;
}

Service::TokenSeen Service::token_seen(const HttpRequest& r, bool accept_cookie) const {
  const TokenSeen bearer = bearer_seen(r, config_.token);
  if (bearer == TokenSeen::right) return TokenSeen::right;
  bool given = bearer == TokenSeen::wrong;
  if (auto q = query_param(r.target, "token")) {
    given = true;
    if (constant_time_equal(*q, config_.token)) return TokenSeen::right;
  }
  if (accept_cookie)
    if (auto c = cookie_value(r.headers, kTokenCookie)) {
      given = true;
      if (constant_time_equal(*c, config_.token)) return TokenSeen::right;
    }
  return given ? TokenSeen::wrong : TokenSeen::none;
}

std::optional<HttpResponse> Service::check_token(const HttpRequest& r, bool accept_cookie) {
  if (config_.token.empty()) return std::nullopt;
  // A throttled address is refused before its token is looked at: guessing gets no answer either way.
  const std::string client = client_of(r);
  const std::string key = throttle_key(client);
  if (const int wait_s = auth_throttle_.blocked_for(key); wait_s > 0) {
    metrics_.error("busy");
    return throttled_response("tokens", wait_s);
  }
  const TokenSeen seen = token_seen(r, accept_cookie);
  if (seen == TokenSeen::right) return std::nullopt;
  metrics_.error("unauthorized");
  // Only a token that was tried counts against the address: a request with none (a page opened without its
  // ?token=, a script that forgot it) guesses nothing, and must not lock out the right token after it.
  const bool tried = seen == TokenSeen::wrong;
  if (tried) auth_throttle_.failed(key);
  log::http()->info("unauthorized: {} {} from {} ({})", r.method, target_path(r.target).substr(0, 200), client,
                    tried ? "a wrong token" : "no token");
  return error_response(proto::ErrorCode::unauthorized,
                        tried ? "the token is wrong (--token of the server; Authorization: Bearer or ?token=)"
                              : "a token is needed: Authorization: Bearer T or ?token=T (the server's --token)");
}

std::optional<HttpResponse> Service::check_host(const HttpRequest& r) {
  const auto h = r.headers.find("host");
  const std::string host = h == r.headers.end() ? std::string() : h->second;
  if (host_allowed(host, config_.listen_host, config_.allow_hosts)) return std::nullopt;
  metrics_.error("forbidden");
  log::http()->info("forbidden: {} {} from {}: Host '{}' is not this server's", r.method, target_path(r.target).substr(0, 200),
                    r.remote_address, host.substr(0, 100));
  return error_response(proto::ErrorCode::forbidden, "Host '" + host.substr(0, 100) + "' is not this server's (a "
                        "name it answers to must be given with --allow-host)");
}

std::optional<HttpResponse> Service::check_origin(const HttpRequest& r) {
  // Browsers send Origin on every WebSocket upgrade and on cross-site and non-GET fetches: a page of another
  // site must not drive this server with the user's token or cookie. Scripts send none.
  const auto o = r.headers.find("origin");
  if (o == r.headers.end()) return std::nullopt;
  const auto h = r.headers.find("host");
  if (origin_allowed(o->second, h == r.headers.end() ? std::string_view() : std::string_view(h->second),
                     config_.allow_origins))
    return std::nullopt;
  metrics_.error("forbidden");
  log::http()->info("forbidden: {} {} from {}: Origin '{}'", r.method, target_path(r.target).substr(0, 200), r.remote_address,
                    o->second.substr(0, 100));
  return error_response(proto::ErrorCode::forbidden,
                        "origin '" + o->second.substr(0, 100) + "' is not allowed (--allow-origin names others)");
}

}  // namespace iso::server
