// The Host, Origin and Content-Type rules against DNS rebinding and cross-site requests (browser_guard.h).
#include "iso/server/browser_guard.h"

#include <gtest/gtest.h>

namespace iso::server {
namespace {

TEST(BrowserGuard, HostNamesAreParsedWithoutThePortAndInLowerCase) {
  EXPECT_EQ(host_name("Example.COM:8080"), "example.com");
  EXPECT_EQ(host_name("127.0.0.1"), "127.0.0.1");
  EXPECT_EQ(host_name("127.0.0.1:0"), "127.0.0.1");
  EXPECT_EQ(host_name("[::1]:8080"), "::1");
  EXPECT_EQ(host_name("[::1]"), "::1");
  EXPECT_EQ(host_name(" localhost:80 "), "localhost");
  // Malformed: no name at all, an unclosed bracket, a port that is not a number, characters no name has.
  EXPECT_EQ(host_name(""), "");
  EXPECT_EQ(host_name(":8080"), "");
  EXPECT_EQ(host_name("[::1"), "");
  EXPECT_EQ(host_name("[::1]x"), "");
  EXPECT_EQ(host_name("a.b:80x"), "");
  EXPECT_EQ(host_name("a b"), "");
  EXPECT_EQ(host_name("a/b"), "");
  EXPECT_EQ(host_name("user@a.b"), "");
}

TEST(BrowserGuard, IpLiteralsLocalhostTheListenHostAndAllowedNamesPassOthersDoNot) {
  const std::vector<std::string> none;
  for (const char* ok : {"127.0.0.1:8080", "10.1.2.3", "[::1]:80", "[2001:db8::7]:8080", "localhost:8080",
                         "LOCALHOST", "app.localhost:3000"})
    EXPECT_TRUE(host_allowed(ok, "127.0.0.1", none)) << ok;
  // DNS rebinding: a name that now resolves to us, with or without our port.
  for (const char* bad : {"evil.example", "evil.example:8080", "localhost.evil.example", "127.0.0.1.evil.example",
                          "", "[::1", "evil.example:80x"})
    EXPECT_FALSE(host_allowed(bad, "127.0.0.1", none)) << bad;
  EXPECT_TRUE(host_allowed("viz.hospital.example:8080", "viz.hospital.example", none)) << "the listen host";
  EXPECT_TRUE(host_allowed("Viz.Example:443", "0.0.0.0", {"viz.example"})) << "--allow-host, any case";
  EXPECT_FALSE(host_allowed("other.example", "0.0.0.0", {"viz.example"}));
  EXPECT_TRUE(host_allowed("anything.example", "0.0.0.0", {"*"}));
}

TEST(BrowserGuard, OriginsMustBeTheServersOwnOrAllowed) {
  const std::vector<std::string> none;
  EXPECT_TRUE(origin_allowed("http://127.0.0.1:8080", "127.0.0.1:8080", none));
  EXPECT_TRUE(origin_allowed("http://LocalHost:8080", "localhost:8080", none));
  EXPECT_FALSE(origin_allowed("http://evil.example", "127.0.0.1:8080", none));
  EXPECT_FALSE(origin_allowed("http://127.0.0.1:9999", "127.0.0.1:8080", none)) << "another port is another site";
  EXPECT_FALSE(origin_allowed("null", "127.0.0.1:8080", none)) << "sandboxed frames and file:// pages";
  EXPECT_FALSE(origin_allowed("http://127.0.0.1:8080", "", none));
  EXPECT_TRUE(origin_allowed("https://viewer.example", "127.0.0.1:8080", {"https://viewer.example"}));
  EXPECT_FALSE(origin_allowed("https://viewer.example.evil", "127.0.0.1:8080", {"https://viewer.example"}));
  EXPECT_TRUE(origin_allowed("http://any.example", "127.0.0.1:8080", {"*"}));
}

TEST(BrowserGuard, OnlyApplicationJsonIsJson) {
  for (const char* ok : {"application/json", "application/json; charset=utf-8", "Application/JSON", " application/json "})
    EXPECT_TRUE(is_json_content_type(ok)) << ok;
  for (const char* bad : {"", "text/plain", "application/x-www-form-urlencoded", "multipart/form-data; boundary=x",
                          "application/jsonp", "text/json"})
    EXPECT_FALSE(is_json_content_type(bad)) << bad;
}

}  // namespace
}  // namespace iso::server
