// Client addresses behind trusted proxies and the throttle's key (client_address.h).
#include "iso/server/client_address.h"

#include <gtest/gtest.h>

namespace iso::server {
namespace {

std::vector<IpNetwork> nets(std::initializer_list<const char*> texts) {
  std::vector<IpNetwork> out;
  for (const char* t : texts) out.push_back(*parse_network(t));
  return out;
}

TEST(ClientAddress, NetworksParseAndContainTheirAddresses) {
  for (const char* bad : {"", "10.0.0.0/33", "::/129", "10.0.0.0/", "10.0.0/8", "example.com", "10.0.0.0/8x"})
    EXPECT_FALSE(parse_network(bad)) << bad;
  const auto ten = *parse_network("10.0.0.0/8");
  EXPECT_TRUE(in_network("10.255.1.2", ten));
  EXPECT_FALSE(in_network("11.0.0.1", ten));
  EXPECT_TRUE(in_network("::ffff:10.1.2.3", ten)) << "IPv4-mapped IPv6 is IPv4";
  EXPECT_FALSE(in_network("::1", ten));
  const auto one = *parse_network("127.0.0.1");
  EXPECT_TRUE(in_network("127.0.0.1", one));
  EXPECT_FALSE(in_network("127.0.0.2", one));
  const auto v6 = *parse_network("2001:db8::/33");
  EXPECT_TRUE(in_network("2001:db8:7fff::1", v6));
  EXPECT_FALSE(in_network("2001:db8:8000::1", v6));
  EXPECT_TRUE(in_network("1.2.3.4", *parse_network("0.0.0.0/0")));
}

TEST(ClientAddress, OnlyATrustedProxysForwardedAddressIsBelieved) {
  const auto proxies = nets({"10.0.0.0/8", "127.0.0.1"});
  EXPECT_EQ(client_address("10.1.1.1", "203.0.113.7", proxies), "203.0.113.7");
  // Read from the right: proxies append; a client can only prepend lies.
  EXPECT_EQ(client_address("10.1.1.1", "198.51.100.1, 203.0.113.7, 10.2.2.2", proxies), "203.0.113.7");
  EXPECT_EQ(client_address("10.1.1.1", "10.3.3.3, 10.2.2.2", proxies), "10.1.1.1") << "only proxies: the peer";
  EXPECT_EQ(client_address("10.1.1.1", "not-an-address", proxies), "10.1.1.1");
  EXPECT_EQ(client_address("10.1.1.1", "", proxies), "10.1.1.1");
  // From anyone else the header is ignored.
  EXPECT_EQ(client_address("198.51.100.9", "203.0.113.7", proxies), "198.51.100.9");
  EXPECT_EQ(client_address("10.1.1.1", "203.0.113.7", {}), "10.1.1.1") << "no trusted proxy configured";
  EXPECT_EQ(client_address("127.0.0.1", "[2001:db8::5]", proxies), "[2001:db8::5]");
}

TEST(ClientAddress, IPv6ClientsAreThrottledByTheirSlash64) {
  EXPECT_EQ(throttle_key("203.0.113.7"), "203.0.113.7");
  EXPECT_EQ(throttle_key("2001:db8:1:2:aaaa:bbbb:cccc:dddd"), "2001:db8:1:2::/64");
  EXPECT_EQ(throttle_key("2001:db8:1:2::1"), throttle_key("2001:db8:1:2:ffff::9"));
  EXPECT_NE(throttle_key("2001:db8:1:2::1"), throttle_key("2001:db8:1:3::1"));
  EXPECT_EQ(throttle_key("::ffff:192.0.2.1"), "::ffff:192.0.2.1") << "IPv4-mapped: kept whole";
}

}  // namespace
}  // namespace iso::server
