#pragma once
/// \file test_client.h
/// Small WebSocket and HTTP clients for the live server tests, and the server process they talk to. All Beast
/// code is in test_client.cpp (one translation unit); nothing here includes Boost.

#include <chrono>
#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace isotest {

using namespace std::chrono_literals;

/// One message received on a WebSocket.
struct WsMessage {
  bool binary = false;
  std::string data;
  std::chrono::steady_clock::time_point received;
};

/// A WebSocket client on 127.0.0.1 with its own IO thread: a read loop queues every message, writes are queued
/// and sent in order. Thread-safe.
class WsClient {
 public:
  /// Connects and upgrades `target` ("/ws?dataset=sphere"); throws std::runtime_error when the connection or the
  /// upgrade fails (the message has the HTTP status of a refused upgrade) or takes over `timeout`.
  explicit WsClient(int port, const std::string& target = "/ws", std::chrono::milliseconds timeout = 10s);
  ~WsClient();
  WsClient(const WsClient&) = delete;
  WsClient& operator=(const WsClient&) = delete;

  void send_text(std::string text);
  void send_binary(std::string data);
  /// The next message, or nullopt when none came within `timeout` or the connection closed.
  std::optional<WsMessage> read(std::chrono::milliseconds timeout);
  /// The next text message whose JSON has `"type": type` (others are skipped, binary frames too).
  std::optional<std::string> read_text_of_type(const std::string& type, std::chrono::milliseconds timeout);
  /// Waits until the server closed the connection (or the read failed); true when it did within `timeout`.
  bool wait_closed(std::chrono::milliseconds timeout);
  bool closed() const;
  /// The close code the server sent (0: none, e.g. the socket just ended); valid once closed().
  int close_code() const;
  /// Why the read loop ended ("closed", or the error message).
  std::string close_reason() const;
  /// Sends a close frame (normal) and waits up to 2 s for the server's.
  void close();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// The status of a WebSocket upgrade of `target` that the server may refuse (101 when it was accepted).
int ws_upgrade_status(int port, const std::string& target, std::string* body = nullptr);

struct HttpResult {
  int status = 0;
  std::string content_type;
  std::string body;
  std::map<std::string, std::string> headers;  ///< lower-case names
};
/// One HTTP/1.1 request to 127.0.0.1:port; throws std::runtime_error on a transport error or a timeout. The
/// target is sent as given (no normalisation), so traversal attempts reach the server unchanged.
HttpResult http_request(int port, const std::string& method, const std::string& target, const std::string& body = {},
                        const std::map<std::string, std::string>& headers = {},
                        std::chrono::milliseconds timeout = 30s);

/// `isowave serve` as a child process on 127.0.0.1:0. The destructor stops it: SIGTERM, up to 3 s, then SIGKILL.
class ServerProcess {
 public:
  /// Starts `ISOWAVE_BIN serve --listen 127.0.0.1:0 --port-file F <args>` with stderr to a log file and waits
  /// (bounded) for the port file; throws std::runtime_error with the log when it exits or times out.
  explicit ServerProcess(const std::vector<std::string>& args, std::chrono::milliseconds start_timeout = 60s);
  ~ServerProcess();
  ServerProcess(const ServerProcess&) = delete;
  ServerProcess& operator=(const ServerProcess&) = delete;

  int port() const { return port_; }
  int pid() const { return pid_; }
  /// Sends SIGTERM and waits up to `timeout` for the exit; the exit status (WEXITSTATUS, or 128 + signal), or
  /// nullopt when it is still running then.
  std::optional<int> terminate_and_wait(std::chrono::milliseconds timeout, int signal = 15 /* SIGTERM: drains */);
  /// Waits up to `timeout` for an exit the server makes by itself (a drain); as terminate_and_wait.
  std::optional<int> wait_exit(std::chrono::milliseconds timeout) { return terminate_and_wait(timeout, 0); }
  /// Waits until the server log contains `text` (bounded); true when it did.
  bool wait_for_log(const std::string& text, std::chrono::milliseconds timeout) const;
  std::string log() const;
  /// A fresh temporary folder (removed in the destructor), for the tests' own files.
  const std::string& temp_dir() const { return dir_; }

 private:
  void stop();
  int pid_ = -1;
  int port_ = 0;
  bool exited_ = false;
  std::string dir_, log_path_;
};

/// A fresh temporary directory under /tmp, removed (recursively) when the object goes.
class TempDir {
 public:
  TempDir();
  ~TempDir();
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

}  // namespace isotest
