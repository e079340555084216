#pragma once
/// \file browser_guard.h
/// What a browser can be made to send on its user's behalf, refused before anything else is looked at:
/// - a Host that is not this server's: after DNS rebinding, a page of evil.example whose name now resolves to
///   127.0.0.1 is same-origin with itself, so its Origin matches its Host and only the Host tells;
/// - a page of another Origin driving the API or the WebSocket (CSRF);
/// - a POST body that is not `application/json`: a cross-site form or a `text/plain` fetch needs no CORS
///   preflight, while `application/json` from another site does (and gets no CORS answer here).
/// Pure functions of header values, so they are tested without sockets.

#include <string>
#include <string_view>
#include <vector>

namespace iso::server {

/// The host name of a Host header value, lower case: "A.b:8080" → "a.b", "[::1]:80" → "::1", "::1" stays. Empty
/// when the value is malformed (an unclosed '[', a non-numeric port, characters no host name has).
std::string host_name(std::string_view host_header);

/// Whether a request with this Host may be served: IP literals (DNS rebinding needs a name, so they are safe),
/// `localhost` and `*.localhost`, the listen host,
/// and the names in `allow_hosts` (`--allow-host`; "*" allows any). An empty or malformed Host is refused.
bool host_allowed(std::string_view host_header, const std::string& listen_host,
                  const std::vector<std::string>& allow_hosts);

/// Whether an Origin may use the API: with no `allow_origins`, the page's own server (scheme://Host, as the
/// browser sent Host); else one of them exactly, or "*".
bool origin_allowed(std::string_view origin, std::string_view host_header,
                    const std::vector<std::string>& allow_origins);

/// `application/json`, with or without parameters (`; charset=utf-8`), in any letter case.
bool is_json_content_type(std::string_view content_type);

}  // namespace iso::server
