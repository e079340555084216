// `isowave token`: a new random token for `serve --token-file` (256 bits from the kernel's CSPRNG, as hex).
#include <fcntl.h>
#include <sys/random.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <memory>
#include <stdexcept>
#include <string>

#include "isowave/commands.h"

namespace iso::cli {
namespace {

std::string new_token() {
  unsigned char bytes[32];
  std::size_t got = 0;
  while (got < sizeof(bytes)) {
    const ssize_t n = getrandom(bytes + got, sizeof(bytes) - got, 0);
    if (n < 0) {
      if (errno == EINTR) continue;
      throw std::runtime_error(std::string("getrandom failed: ") + std::strerror(errno));
    }
    got += static_cast<std::size_t>(n);
  }
  static const char* const hex = "0123456789abcdef";
  std::string out;
  for (unsigned char b : bytes) {
    out += hex[b >> 4];
    out += hex[b & 15];
  }
  return out;
}

/// Writes the token to a new file readable by its owner only; an existing file is never overwritten.
void write_token_file(const std::string& path, const std::string& token) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, S_IRUSR | S_IWUSR);
  if (fd < 0)
    throw std::runtime_error(path + ": " + std::strerror(errno) + (errno == EEXIST ? " (not overwritten)" : ""));
  const std::string line = token + "\n";
  const bool ok = ::write(fd, line.data(), line.size()) == static_cast<ssize_t>(line.size());
  ::close(fd);
  if (!ok) throw std::runtime_error(path + ": write failed");
}

}  // namespace

void register_token(CLI::App& app) {
  auto out = std::make_shared<std::string>();
  CLI::App* sub = app.add_subcommand("token", "Print a new random token (256 bits, hex) for serve --token/--token-file");
  sub->add_option("--out", *out, "Write it to this new file (mode 0600) instead of printing it");
  sub->callback([out] {
    const std::string token = new_token();
    if (out->empty()) std::printf("%s\n", token.c_str());
    else write_token_file(*out, token);
  });
}

}  // namespace iso::cli
