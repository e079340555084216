// ServerProcess and TempDir: fork/exec of `isowave serve`, bounded waits, SIGTERM then SIGKILL on teardown.
#include <fcntl.h>
#include <signal.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <thread>

#include "test_client.h"

#ifndef ISOWAVE_BIN
#define ISOWAVE_BIN "isowave"
#endif

namespace isotest {
namespace {

std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::string make_temp_dir() {
  std::string tmpl = "/tmp/isowave-test-XXXXXX";
  if (!mkdtemp(tmpl.data())) throw std::runtime_error(std::string("mkdtemp: ") + std::strerror(errno));
  return tmpl;
}

}  // namespace

const char* isowave_binary();

TempDir::TempDir() : path_(make_temp_dir()) {}
TempDir::~TempDir() {
  std::error_code ec;
  std::filesystem::remove_all(path_, ec);
}

ServerProcess::ServerProcess(const std::vector<std::string>& args, std::chrono::milliseconds start_timeout)
    : dir_(make_temp_dir()) {
  log_path_ = dir_ + "/server.log";
  const std::string port_file = dir_ + "/port";
  std::vector<std::string> argv_s = {isowave_binary(), "serve", "--listen", "127.0.0.1:0", "--port-file", port_file};
  argv_s.insert(argv_s.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& a : argv_s) argv.push_back(a.data());
  argv.push_back(nullptr);
  const int log_fd = ::open(log_path_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (log_fd < 0) throw std::runtime_error("cannot create " + log_path_);
  pid_ = ::fork();
  if (pid_ < 0) {
    ::close(log_fd);
    throw std::runtime_error(std::string("fork: ") + std::strerror(errno));
  }
  if (pid_ == 0) {
    ::dup2(log_fd, 1);
    ::dup2(log_fd, 2);
    ::execv(argv[0], argv.data());
    std::_Exit(127);
  }
  ::close(log_fd);
  // Bounded wait for the port file (the server writes it once it listens), or the server's exit.
  const auto deadline = std::chrono::steady_clock::now() + start_timeout;
  while (std::chrono::steady_clock::now() < deadline) {
    int status = 0;
    if (::waitpid(pid_, &status, WNOHANG) == pid_) {
      exited_ = true;
      const std::string text = log();
      stop();
      throw std::runtime_error("isowave serve exited during start-up (status " + std::to_string(status) + "):\n" + text);
    }
    const std::string p = read_file(port_file);
    if (!p.empty() && p.back() == '\n') {
      port_ = std::atoi(p.c_str());
      if (port_ > 0) return;
    } else if (!p.empty() && std::atoi(p.c_str()) > 0 && p.find_first_not_of("0123456789") == std::string::npos) {
      // Written without a newline: accept it once it reads back the same twice.
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
      if (read_file(port_file) == p) {
        port_ = std::atoi(p.c_str());
        return;
      }
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  const std::string text = log();
  stop();
  throw std::runtime_error("isowave serve wrote no port file within " + std::to_string(start_timeout.count()) +
                           " ms:\n" + text);
}

ServerProcess::~ServerProcess() { stop(); }

void ServerProcess::stop() {
  if (pid_ > 0 && !exited_) {
    // SIGINT stops at once; SIGTERM would drain first (a render in flight would hold the teardown).
    if (!terminate_and_wait(std::chrono::milliseconds(3000), SIGINT)) {
      ::kill(pid_, SIGKILL);
      int status = 0;
      ::waitpid(pid_, &status, 0);
      exited_ = true;
    }
  }
  if (!dir_.empty()) {
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);
    dir_.clear();
  }
}

std::optional<int> ServerProcess::terminate_and_wait(std::chrono::milliseconds timeout, int sig) {
  if (pid_ <= 0) return std::nullopt;
  if (!exited_ && sig != 0) ::kill(pid_, sig);
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (!exited_) {
    int status = 0;
    const pid_t r = ::waitpid(pid_, &status, WNOHANG);
    if (r == pid_) {
      exited_ = true;
      return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    }
    if (std::chrono::steady_clock::now() >= deadline) return std::nullopt;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return std::nullopt;  // already reaped before
}

bool ServerProcess::wait_for_log(const std::string& text, std::chrono::milliseconds timeout) const {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < deadline) {
    if (log().find(text) != std::string::npos) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return log().find(text) != std::string::npos;
}

std::string ServerProcess::log() const { return read_file(log_path_); }

const char* isowave_binary() {
  return ISOWAVE_BIN;  // the binary of the build these tests belong to (never one found on PATH)
}

}  // namespace isotest
