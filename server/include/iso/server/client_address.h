#pragma once
/// \file client_address.h
/// Who a request comes from, for the wrong-token throttle: behind a reverse proxy every connection comes from the
/// proxy, so ten wrong tokens from anyone would lock out everyone. With `--trusted-proxy CIDR`, a connection
/// from such a proxy is attributed to the address it forwards (`X-Forwarded-For`, read from the right: the
/// nearest address that is not itself a trusted proxy); from anywhere else the header is ignored, since a client
/// could write anything there. IPv6 clients are keyed by their /64, which one subscriber holds whole.

#include <array>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace iso::server {

/// An IPv4 or IPv6 network: "10.0.0.0/8", "::1/128", "192.168.1.7" (a single address).
struct IpNetwork {
  bool v6 = false;
  std::array<unsigned char, 16> bytes{};  ///< the first 4 for IPv4
  int prefix = 0;
};
/// A numeric IPv4 or IPv6 address ("127.0.0.1", "::1", "[::1]").
bool is_ip_address(std::string_view text);
/// Parses a CIDR or a single address; nullopt when it is neither (or the prefix is out of range).
std::optional<IpNetwork> parse_network(std::string_view text);
/// Whether the numeric address `address` lies in `network` (IPv4-mapped IPv6 addresses count as IPv4).
bool in_network(std::string_view address, const IpNetwork& network);

/// The client's address: `remote` itself, unless it is a trusted proxy and `forwarded_for` names one.
std::string client_address(const std::string& remote, std::string_view forwarded_for,
                           const std::vector<IpNetwork>& trusted_proxies);

/// The throttle's key for an address: itself for IPv4, its /64 for IPv6 ("2001:db8:1:2::/64").
std::string throttle_key(const std::string& address);

}  // namespace iso::server
