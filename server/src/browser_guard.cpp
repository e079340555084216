// Host, Origin and Content-Type rules against DNS rebinding and cross-site requests (browser_guard.h).
#include "iso/server/browser_guard.h"

#include <algorithm>
#include <cctype>

#include "iso/server/client_address.h"

namespace iso::server {
namespace {

std::string lower(std::string_view s) {
  std::string out(s);
  for (auto& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

bool all_digits(std::string_view s) {
  return !s.empty() && std::all_of(s.begin(), s.end(), [](char c) { return c >= '0' && c <= '9'; });
}

bool has_suffix(std::string_view s, std::string_view suffix) {
  return s.size() >= suffix.size() && s.substr(s.size() - suffix.size()) == suffix;
}

}  // namespace

std::string host_name(std::string_view h) {
  while (!h.empty() && (h.front() == ' ' || h.front() == '\t')) h.remove_prefix(1);
  while (!h.empty() && (h.back() == ' ' || h.back() == '\t')) h.remove_suffix(1);
  if (h.empty()) return {};
  std::string_view name;
  if (h.front() == '[') {  // [v6] or [v6]:port
    const auto close = h.find(']');
    if (close == std::string_view::npos) return {};
    const std::string_view rest = h.substr(close + 1);
    if (!rest.empty() && !(rest.front() == ':' && all_digits(rest.substr(1)))) return {};
    name = h.substr(1, close - 1);
  } else if (std::count(h.begin(), h.end(), ':') > 1) {
    name = h;  // a bare IPv6 address (not valid in a Host header, but unambiguous)
  } else {
    const auto colon = h.find(':');
    if (colon != std::string_view::npos && !all_digits(h.substr(colon + 1))) return {};
    name = h.substr(0, colon);
  }
  if (name.empty()) return {};
  for (char c : name)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '-' || c == '_' || c == ':' || c == '%'))
      return {};
  return lower(name);
}

bool host_allowed(std::string_view host_header, const std::string& listen_host,
                  const std::vector<std::string>& allow_hosts) {
  if (std::find(allow_hosts.begin(), allow_hosts.end(), "*") != allow_hosts.end()) return true;
  const std::string name = host_name(host_header);
  if (name.empty()) return false;
  if (is_ip_address(name) || name == "localhost" || has_suffix(name, ".localhost")) return true;
  if (name == lower(listen_host)) return true;
  return std::any_of(allow_hosts.begin(), allow_hosts.end(), [&](const std::string& a) { return lower(a) == name; });
}

bool origin_allowed(std::string_view origin, std::string_view host_header,
                    const std::vector<std::string>& allow_origins) {
  if (!allow_origins.empty())
    return std::find(allow_origins.begin(), allow_origins.end(), origin) != allow_origins.end() ||
           std::find(allow_origins.begin(), allow_origins.end(), "*") != allow_origins.end();
  const auto scheme = origin.find("://");
  if (scheme == std::string_view::npos || host_header.empty()) return false;
  return lower(origin.substr(scheme + 3)) == lower(host_header);
}

bool is_json_content_type(std::string_view ct) {
  const auto semi = ct.find(';');
  std::string_view type = ct.substr(0, semi);
  while (!type.empty() && type.back() == ' ') type.remove_suffix(1);
  while (!type.empty() && type.front() == ' ') type.remove_prefix(1);
  return lower(type) == "application/json";
}

}  // namespace iso::server
