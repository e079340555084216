// Client addresses behind trusted proxies and the throttle's per-subscriber key (client_address.h).
#include "iso/server/client_address.h"

#include <arpa/inet.h>

#include <cstring>

namespace iso::server {
namespace {

/// The address as 16 bytes (IPv4 in the first 4, IPv4-mapped IPv6 folded back to IPv4).
bool parse_address(std::string_view text, bool& v6, std::array<unsigned char, 16>& out) {
  std::string s(text);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.pop_back();
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.erase(s.begin());
  if (s.size() > 2 && s.front() == '[' && s.back() == ']') s = s.substr(1, s.size() - 2);
  out.fill(0);
  if (inet_pton(AF_INET, s.c_str(), out.data()) == 1) {
    v6 = false;
    return true;
  }
  if (inet_pton(AF_INET6, s.c_str(), out.data()) != 1) return false;
  static const unsigned char mapped[12] = {0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0xff, 0xff};
  if (std::memcmp(out.data(), mapped, 12) == 0) {
    std::memmove(out.data(), out.data() + 12, 4);
    std::memset(out.data() + 4, 0, 12);
    v6 = false;
  } else {
    v6 = true;
  }
  return true;
}

}  // namespace

bool is_ip_address(std::string_view text) {
  bool v6 = false;
  std::array<unsigned char, 16> bytes{};
  return parse_address(text, v6, bytes);
}

std::optional<IpNetwork> parse_network(std::string_view text) {
  IpNetwork n;
  const auto slash = text.find('/');
  if (!parse_address(text.substr(0, slash), n.v6, n.bytes)) return std::nullopt;
  const int max = n.v6 ? 128 : 32;
  n.prefix = max;
  if (slash != std::string_view::npos) {
    const std::string_view p = text.substr(slash + 1);
    if (p.empty() || p.size() > 3) return std::nullopt;
    int v = 0;
    for (char c : p) {
      if (c < '0' || c > '9') return std::nullopt;
      v = v * 10 + (c - '0');
    }
    if (v > max) return std::nullopt;
    n.prefix = v;
  }
  return n;
}

bool in_network(std::string_view address, const IpNetwork& net) {
  bool v6 = false;
  std::array<unsigned char, 16> a{};
  if (!parse_address(address, v6, a) || v6 != net.v6) return false;
  int bits = net.prefix;
  for (std::size_t i = 0; bits > 0; ++i, bits -= 8) {
    const unsigned mask = bits >= 8 ? 0xffu : (0xffu << (8 - bits)) & 0xffu;
    if ((a[i] & mask) != (net.bytes[i] & mask)) return false;
  }
  return true;
}

std::string client_address(const std::string& remote, std::string_view forwarded_for,
                           const std::vector<IpNetwork>& trusted) {
  auto is_trusted = [&](std::string_view addr) {
    for (const auto& n : trusted)
      if (in_network(addr, n)) return true;
    return false;
  };
  if (trusted.empty() || forwarded_for.empty() || !is_trusted(remote)) return remote;
  // From the right: the proxies append; the first address that is not one of ours is the client.
  std::string_view rest = forwarded_for;
  while (!rest.empty()) {
    const auto comma = rest.rfind(',');
    std::string_view item = comma == std::string_view::npos ? rest : rest.substr(comma + 1);
    rest = comma == std::string_view::npos ? std::string_view() : rest.substr(0, comma);
    while (!item.empty() && item.front() == ' ') item.remove_prefix(1);
    while (!item.empty() && item.back() == ' ') item.remove_suffix(1);
    if (!is_ip_address(item)) return remote;  // garbage: attribute it to the proxy, not to a name
    if (!is_trusted(item)) return std::string(item);
  }
  return remote;
}

std::string throttle_key(const std::string& address) {
  bool v6 = false;
  std::array<unsigned char, 16> a{};
  if (!parse_address(address, v6, a) || !v6) return address;
  std::memset(a.data() + 8, 0, 8);
  char text[INET6_ADDRSTRLEN];
  if (inet_ntop(AF_INET6, a.data(), text, sizeof(text)) == nullptr) return address;
  return std::string(text) + "/64";
}

}  // namespace iso::server
