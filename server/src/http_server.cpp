// The Beast layer: accept, read HTTP with limits, hand upgrades to WebSocket sessions, write responses and
// frames. Everything else is Service's (service.h). Modelled on Beast's advanced_server and chat-multi examples:
// a strand per connection, one async_write in flight, timeouts on every read.
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/signal_set.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>

#include <netinet/in.h>
#include <netinet/tcp.h>
#include <sys/socket.h>

#include <array>
#include <atomic>
#include <type_traits>
#include <variant>
#include <cerrno>
#include <cstring>
#include <deque>
#include <fstream>
#include <memory>
#include <thread>
#include <vector>

#include "iso/server/server.h"
#include "iso/server/service.h"
#include "logging.h"

namespace iso::server {
namespace {

/// Unsent bytes the kernel may hold per socket before a write waits (see on_accept).
constexpr int kSendLowat = 128 * 1024;

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;

/// One open connection (HTTP, or the WebSocket it became), counted against --max-connections while it lives.
/// The count is shared: connections whose handlers the io_context destroys at the very end outlive the listener.
class ConnectionSlot {
 public:
  explicit ConnectionSlot(std::shared_ptr<std::atomic<int>> open) : open_(std::move(open)) { open_->fetch_add(1); }
  ~ConnectionSlot() { open_->fetch_sub(1); }
  ConnectionSlot(const ConnectionSlot&) = delete;
  ConnectionSlot& operator=(const ConnectionSlot&) = delete;

 private:
  std::shared_ptr<std::atomic<int>> open_;
};
using Slot = std::shared_ptr<ConnectionSlot>;

/// True at most once a second (per `last`): for warnings that a flood would otherwise repeat thousands of times.
bool once_a_second(std::chrono::steady_clock::time_point& last) {
  const auto now = std::chrono::steady_clock::now();
  if (now - last < std::chrono::seconds(1)) return false;
  last = now;
  return true;
}

/// Errors that only mean the peer went away: not worth a log line above debug.
bool benign(beast::error_code ec) {
  return ec == net::error::operation_aborted || ec == websocket::error::closed || ec == beast::error::timeout ||
         ec == http::error::end_of_stream || ec == net::error::eof || ec == net::error::connection_reset ||
         ec == net::error::broken_pipe;
}

void fail(beast::error_code ec, const char* what) {
  if (benign(ec)) log::http()->debug("{}: {}", what, ec.message());
  else log::http()->info("{}: {}", what, ec.message());
}

template <class Body>
HttpRequest to_request(const http::request<Body>& req, const tcp::socket& socket) {
  HttpRequest r;
  beast::error_code ec;
  const auto peer = socket.remote_endpoint(ec);
  if (!ec) r.remote_address = peer.address().to_string();
  r.method = std::string(req.method_string());
  r.target = std::string(req.target());
  for (const auto& f : req) {
    std::string name(f.name_string());
    for (auto& c : name) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    r.headers[name] = std::string(f.value());
  }
  if constexpr (std::is_same_v<Body, http::string_body>) r.body = req.body();
  return r;
}

http::response<http::string_body> to_beast(HttpResponse&& r, unsigned version, bool keep_alive, bool head) {
  http::response<http::string_body> res{static_cast<http::status>(r.status), version};
  res.set(http::field::server, "isowave");
  res.set(http::field::content_type, r.content_type);
  for (auto& [k, v] : r.headers) res.set(k, v);
  res.keep_alive(keep_alive);
  if (head) {
    res.content_length(r.body.size());
  } else {
    res.body() = std::move(r.body);
    res.prepare_payload();
  }
  return res;
}

// ---- WebSocket ----

class WebSocketConnection : public ClientConnection, public std::enable_shared_from_this<WebSocketConnection> {
 public:
  WebSocketConnection(tcp::socket&& socket, Service& service, Slot slot)
      : ws_(std::move(socket)), service_(service), slot_(std::move(slot)) {}
  // Frames still queued when the connection goes were never written: their senders learn it here.
  ~WebSocketConnection() override {
    for (Out& o : queue_) finish(o, 0);
  }

  /// `request` is `req` as the service saw it when it allowed the upgrade.
  void run(http::request<http::string_body> req, HttpRequest request) {
    request_ = std::move(request);
    websocket::stream_base::timeout t = websocket::stream_base::timeout::suggested(beast::role_type::server);
    t.idle_timeout = std::chrono::seconds(service_.config().idle_timeout_s);
    ws_.set_option(t);
    ws_.set_option(websocket::stream_base::decorator(
        [](websocket::response_type& res) { res.set(http::field::server, "isowave"); }));
    // Over the limit, Beast fails the read and closes with 1009 (too big); bad UTF-8 closes with 1007.
    ws_.read_message_max(service_.config().max_message_bytes);
    ws_.async_accept(req, beast::bind_front_handler(&WebSocketConnection::on_accept, shared_from_this()));
  }

  void send_text(std::string text) override {
    net::post(ws_.get_executor(), [self = shared_from_this(), t = std::move(text)]() mutable {
      if (self->queue_.size() >= kMaxQueued) {
        // A client that never reads: drop it rather than buffer without bound.
        self->close(1008, "client is not reading");
        return;
      }
      self->queue_.push_back(Out{std::move(t), {}, false, nullptr});
      self->write_next();
    });
  }

  void send_frame(std::vector<std::uint8_t> message, FrameDone done) override {
    net::post(ws_.get_executor(), [self = shared_from_this(), m = std::move(message), d = std::move(done)]() mutable {
      // Latest wins on the wire too: a frame not yet being written is replaced by the newer one.
      for (std::size_t i = self->writing_ ? 1 : 0; i < self->queue_.size(); ++i)
        if (self->queue_[i].binary) {
          finish(self->queue_[i], 0);
          self->queue_[i].bytes = std::move(m);
          self->queue_[i].done = std::move(d);
          return;
        }
      self->queue_.push_back(Out{{}, std::move(m), true, std::move(d)});
      self->write_next();
    });
  }

  void close(int code, std::string reason) override {
    net::post(ws_.get_executor(), [self = shared_from_this(), code, r = std::move(reason)] {
      if (self->closing_ || !self->open_) return;
      self->closing_ = true;
      self->ws_.async_close(websocket::close_reason(static_cast<websocket::close_code>(code), r),
                            [self](beast::error_code ec) {
                              if (ec) fail(ec, "ws close");
                            });
    });
  }

 private:
  static constexpr std::size_t kMaxQueued = 256;
  struct Out {
    std::string text;
    std::vector<std::uint8_t> bytes;
    bool binary;
    FrameDone done;  ///< frames: told once, when written or dropped
  };
  static void finish(Out& o, std::size_t written) {
    if (!o.done) return;
    FrameDone d = std::move(o.done);
    o.done = nullptr;
    d(written);
  }


  void on_accept(beast::error_code ec) {
    if (ec) {
      service_.give_session_slot(service_.client_key(request_));  // no session was opened
      return fail(ec, "ws accept");
    }
    open_ = true;
    logic_ = service_.open_ws(request_, weak_from_this());
    read();
  }

  void read() {
    ws_.async_read(buffer_, beast::bind_front_handler(&WebSocketConnection::on_read, shared_from_this()));
  }

  void on_read(beast::error_code ec, std::size_t bytes) {
    if (ec) {
      fail(ec, "ws read");
      open_ = false;
      if (logic_) logic_->on_close();
      return;
    }
    if (ws_.got_text()) {
      const auto data = buffer_.cdata();
      logic_->on_text(std::string_view(static_cast<const char*>(data.data()), data.size()));
    } else {
      logic_->on_binary(bytes);
    }
    buffer_.consume(buffer_.size());
    read();
  }

  void write_next() {
    if (writing_ || queue_.empty() || !open_ || closing_) return;
    writing_ = true;
    Out& o = queue_.front();
    ws_.binary(o.binary);
    auto handler = beast::bind_front_handler(&WebSocketConnection::on_write, shared_from_this());
    if (o.binary) ws_.async_write(net::buffer(o.bytes), std::move(handler));
    else ws_.async_write(net::buffer(o.text), std::move(handler));
  }

  void on_write(beast::error_code ec, std::size_t) {
    writing_ = false;
    if (ec) {
      fail(ec, "ws write");
      for (Out& o : queue_) finish(o, 0);
      queue_.clear();
      return;
    }
    finish(queue_.front(), queue_.front().binary ? queue_.front().bytes.size() : 0);
    queue_.pop_front();
    write_next();
  }

  websocket::stream<beast::tcp_stream> ws_;
  Service& service_;
  Slot slot_;
  HttpRequest request_;
  std::shared_ptr<WsSession> logic_;
  beast::flat_buffer buffer_;
  std::deque<Out> queue_;
  bool writing_ = false, open_ = false, closing_ = false;
};

// ---- HTTP ----

class HttpConnection : public std::enable_shared_from_this<HttpConnection> {
 public:
  HttpConnection(tcp::socket&& socket, Service& service, Slot slot)
      : stream_(std::move(socket)), service_(service), slot_(std::move(slot)) {}

  void run() {
    net::dispatch(stream_.get_executor(), beast::bind_front_handler(&HttpConnection::read, shared_from_this()));
  }

 private:
  /// The header first (any Content-Length: the body's limit depends on the request), then either an upload
  /// streamed to a file or the usual body into a string of at most --max-body-bytes.
  void read() {
    header_parser_.emplace();
    header_parser_->header_limit(16 * 1024);
    header_parser_->body_limit(boost::none);  // checked below, once the request is known
    stream_.expires_after(std::chrono::seconds(service_.config().request_timeout_s));
    http::async_read_header(stream_, buffer_, *header_parser_,
                            beast::bind_front_handler(&HttpConnection::on_header, shared_from_this()));
  }

  void on_header(beast::error_code ec, std::size_t) {
    if (ec) return fail(ec, "http read");
    const auto& h = header_parser_->get();
    if (Service::is_upload(std::string_view(h.method_string()), std::string_view(h.target())) &&
        !websocket::is_upgrade(h))
      return begin_upload();
    const std::size_t limit = service_.config().max_body_bytes;
    if (header_parser_->content_length() && *header_parser_->content_length() > limit) return body_too_large(h.version());
    parser_.emplace(std::move(*header_parser_));
    header_parser_.reset();
    parser_->body_limit(limit);  // a chunked body is counted as it comes
    http::async_read(stream_, buffer_, *parser_, beast::bind_front_handler(&HttpConnection::on_read, shared_from_this()));
  }

  void body_too_large(unsigned version) {
    HttpResponse r;
    r.status = 413;
    r.body = proto::http_error_json(proto::ErrorCode::too_large, "request body over " +
                                                                     std::to_string(service_.config().max_body_bytes) + " bytes");
    write(std::move(r), version, false, false);
  }

  void on_read(beast::error_code ec, std::size_t) {
    if (ec == http::error::body_limit) return body_too_large(11);
    if (ec) return fail(ec, "http read");
    auto req = parser_->release();
    if (websocket::is_upgrade(req)) {
      HttpRequest r = to_request(req, stream_.socket());
      const std::string host(req[http::field::host]);
      if (r.target.rfind("/ws", 0) != 0 || (r.target.size() > 3 && r.target[3] != '?')) {
        HttpResponse nf;
        nf.status = 404;
        nf.body = proto::http_error_json(proto::ErrorCode::bad_request, "WebSocket endpoint is /ws");
        return write(std::move(nf), req.version(), false, false);
      }
      // Allowed: a session slot is taken (given back below if the handshake fails, else when the session ends).
      if (auto refusal = service_.check_upgrade(r, host)) return write(std::move(*refusal), req.version(), false, false);
      stream_.expires_never();
      std::make_shared<WebSocketConnection>(stream_.release_socket(), service_, slot_)->run(std::move(req), std::move(r));
      return;
    }
    const unsigned version = req.version();
    const bool keep_alive = req.keep_alive();
    const bool head = req.method() == http::verb::head;
    // The response may come from a scheduler or encoder thread: hop back onto this connection's strand.
    answered_ = false;
    Abandon abandon = service_.handle_http(to_request(req, stream_.socket()), [self = shared_from_this(), version, keep_alive, head](HttpResponse&& resp) {
      net::post(self->stream_.get_executor(), [self, version, keep_alive, head, r = std::move(resp)]() mutable {
        self->answered_ = true;
        beast::error_code ignored;
        self->stream_.socket().cancel(ignored);  // ends watch_for_hangup's wait
        self->write(std::move(r), version, keep_alive, head);
      });
    });
    if (abandon) watch_for_hangup(std::move(abandon));
  }

  // ---- uploads: POST /api/datasets, the body streamed to a file under --data-dir ----

  void begin_upload() {
    const auto& h = header_parser_->get();
    const unsigned version = h.version();
    const auto length = header_parser_->content_length();
    auto verdict = service_.begin_upload(to_request(h, stream_.socket()),
                                         length ? std::optional<std::uint64_t>(*length) : std::nullopt);
    if (auto* refusal = std::get_if<HttpResponse>(&verdict)) return refuse_upload(std::move(*refusal), version);
    upload_ = std::get<UploadPtr>(std::move(verdict));
    upload_parser_.emplace(std::move(*header_parser_));
    header_parser_.reset();
    upload_parser_->body_limit(upload_->max_bytes());  // a chunked or unannounced body is cut off past it
    beast::error_code ec;
    upload_parser_->get().body().open(upload_->temp_path().c_str(), beast::file_mode::write_new, ec);
    if (ec) {
      auto r = service_.upload_refused(upload_, 500, proto::ErrorCode::internal, "cannot store the upload: " + ec.message());
      upload_.reset();
      return refuse_upload(std::move(r), version);
    }
    upload_started_ = std::chrono::steady_clock::now();
    upload_bytes_ = 0;
    const auto expect = upload_parser_->get()[http::field::expect];
    if (beast::iequals(expect, "100-continue")) {
      // The client waits for this before it sends the body (curl does for large ones).
      auto cont = std::make_shared<http::response<http::empty_body>>(http::status::continue_, version);
      stream_.expires_after(std::chrono::seconds(service_.config().request_timeout_s));
      return http::async_write(stream_, *cont, [self = shared_from_this(), cont](beast::error_code wec, std::size_t) {
        if (wec) {
          self->upload_.reset();
          return fail(wec, "http write");
        }
        self->read_upload();
      });
    }
    read_upload();
  }

  /// The body, a piece at a time: each piece must come within --request-timeout, and once the upload has taken
  /// that long it must average --min-upload-rate.
  void read_upload() {
    if (upload_parser_->is_done()) return on_upload_read({}, 0);  // an empty body (Content-Length: 0)
    stream_.expires_after(std::chrono::seconds(service_.config().request_timeout_s));
    http::async_read_some(stream_, buffer_, *upload_parser_,
                          beast::bind_front_handler(&HttpConnection::on_upload_read, shared_from_this()));
  }

  void on_upload_read(beast::error_code ec, std::size_t bytes) {
    const unsigned version = upload_parser_->get().version();
    upload_bytes_ += bytes;
    if (ec == http::error::body_limit) {
      auto r = service_.upload_refused(upload_, 413, proto::ErrorCode::too_large,
                                       "the upload is over the server's --max-upload-bytes (" +
                                           std::to_string(upload_->max_bytes()) + ")");
      return end_upload(std::move(r), version);
    }
    if (ec) {
      // A stall (no byte for --request-timeout: the stream closed the socket), the client gone (a truncated
      // body) or a failed socket: nothing can be answered, the ticket removes the file.
      log::http()->info("upload '{}' ended before its body was whole ({} bytes): {}", upload_->name(), upload_bytes_,
                        ec.message());
      upload_.reset();
      upload_parser_.reset();
      return;
    }
    if (upload_parser_->is_done()) {
      upload_parser_->get().body().close();
      const bool keep_alive = upload_parser_->keep_alive();
      upload_parser_.reset();
      stream_.expires_never();  // loading is not reading: the worker answers when it is done
      answered_ = false;
      UploadPtr upload = std::move(upload_);
      service_.finish_upload(std::move(upload), [self = shared_from_this(), version, keep_alive](HttpResponse&& resp) {
        net::post(self->stream_.get_executor(), [self, version, keep_alive, r = std::move(resp)]() mutable {
          self->write(std::move(r), version, keep_alive, false);
        });
      });
      return;
    }
    const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - upload_started_).count();
    const double grace = service_.config().request_timeout_s;
    if (elapsed > grace && double(upload_bytes_) < double(upload_->min_rate()) * elapsed) {
      auto r = service_.upload_refused(upload_, 408, proto::ErrorCode::bad_request,
                                       "the upload is too slow: " + std::to_string(upload_bytes_ >> 10) + " KiB in " +
                                           std::to_string(static_cast<int>(elapsed)) + " s, under the server's "
                                           "--min-upload-rate (" + std::to_string(upload_->min_rate() >> 10) + " KiB/s)");
      return end_upload(std::move(r), version);
    }
    read_upload();
  }

  /// An upload refused before its body was read: the answer, then the connection ends (the body is not read).
  void refuse_upload(HttpResponse&& r, unsigned version) {
    header_parser_.reset();
    write(std::move(r), version, false, false, /*linger=*/true);
  }

  /// An upload refused while its body came: the file goes with the ticket, the connection ends after the answer.
  void end_upload(HttpResponse&& r, unsigned version) {
    upload_parser_.reset();  // closes the file
    upload_.reset();         // removes it
    write(std::move(r), version, false, false, /*linger=*/true);
  }

  /// After an answer sent before the request's body was read: a client still sending it would get a reset (and
  /// might lose the answer) if the socket closed at once, so up to 1 MiB or 2 s in all of it is read and dropped
  /// first.
  void linger() {
    if (lingered_ == 0) stream_.expires_after(std::chrono::seconds(2));  // once: 2 s for the whole of it
    auto buf = std::make_shared<std::array<char, 16384>>();
    stream_.async_read_some(net::buffer(*buf), [self = shared_from_this(), buf](beast::error_code ec, std::size_t n) {
      self->lingered_ += n + 1;
      if (ec || self->lingered_ > (1u << 20)) {
        beast::error_code ignored;
        self->stream_.socket().close(ignored);
        return;
      }
      self->linger();
    });
  }

  /// While a render is made for this connection, waits for the socket to become readable: a peer that closed it
  /// (EOF, a reset) has gone, and its render is abandoned at once rather than finished for nobody. Bytes that
  /// arrive instead (a pipelined request) are left in the socket for the next read.
  void watch_for_hangup(Abandon abandon) {
    stream_.expires_never();  // the request timeout is for reading requests, not for waiting for renders
    stream_.socket().async_wait(
        tcp::socket::wait_read, [self = shared_from_this(), abandon = std::move(abandon)](beast::error_code ec) {
          if (self->answered_) return;
          char byte;
          const ssize_t n = ec ? -1 : ::recv(self->stream_.socket().native_handle(), &byte, 1, MSG_PEEK | MSG_DONTWAIT);
          if (n > 0) return;  // a pipelined request: not a hang-up
          if (n < 0 && !ec && (errno == EAGAIN || errno == EWOULDBLOCK)) return self->watch_for_hangup(abandon);
          log::http()->debug("http client went away before its answer");
          abandon();
        });
  }

  void write(HttpResponse&& r, unsigned version, bool keep_alive, bool head, bool linger = false) {
    auto res = std::make_shared<http::response<http::string_body>>(to_beast(std::move(r), version, keep_alive, head));
    stream_.expires_after(std::chrono::seconds(service_.config().request_timeout_s));
    http::async_write(stream_, *res, [self = shared_from_this(), res, keep_alive, linger](beast::error_code ec, std::size_t) {
      if (ec) return fail(ec, "http write");
      if (!keep_alive) {
        beast::error_code ignored;
        self->stream_.socket().shutdown(tcp::socket::shutdown_send, ignored);
        if (linger) self->linger();
        return;
      }
      self->read();
    });
  }

  beast::tcp_stream stream_;
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::empty_body>> header_parser_;
  std::optional<http::request_parser<http::string_body>> parser_;
  std::optional<http::request_parser<http::file_body>> upload_parser_;
  UploadPtr upload_;  ///< the upload being read (its temporary file goes when this does)
  std::chrono::steady_clock::time_point upload_started_;
  std::uint64_t upload_bytes_ = 0;
  std::size_t lingered_ = 0;
  Service& service_;
  Slot slot_;
  bool answered_ = false;  ///< the answer to the request being served was posted (strand only)
};

/// The listening socket, bound before anything else is set up: a port that is taken fails at once, not after
/// the default dataset's tree was built.
tcp::acceptor bind_acceptor(net::io_context& ioc, const tcp::endpoint& endpoint) {
  tcp::acceptor acceptor(net::make_strand(ioc));
  beast::error_code ec;
  acceptor.open(endpoint.protocol(), ec);
  if (!ec) acceptor.set_option(net::socket_base::reuse_address(true), ec);
  if (!ec) acceptor.bind(endpoint, ec);
  if (!ec) acceptor.listen(net::socket_base::max_listen_connections, ec);
  if (ec)
    throw std::runtime_error("cannot listen on " + endpoint.address().to_string() + ":" +
                             std::to_string(endpoint.port()) + ": " + ec.message());
  return acceptor;
}

class Listener : public std::enable_shared_from_this<Listener> {
 public:
  Listener(net::io_context& ioc, tcp::acceptor acceptor, Service& service)
      : ioc_(ioc), acceptor_(std::move(acceptor)), retry_(acceptor_.get_executor()), service_(service) {}
  unsigned short port() const { return acceptor_.local_endpoint().port(); }
  void run() { accept(); }
  void stop() {
    net::post(acceptor_.get_executor(), [self = shared_from_this()] {
      beast::error_code ec;
      self->acceptor_.close(ec);
      self->retry_.cancel();
    });
  }

 private:
  void accept() {
    acceptor_.async_accept(net::make_strand(ioc_), beast::bind_front_handler(&Listener::on_accept, shared_from_this()));
  }
  void on_accept(beast::error_code ec, tcp::socket socket) {
    if (ec) {
      if (ec == net::error::operation_aborted) return;
      // Out of file descriptors (EMFILE, ENFILE) or memory: the connection stays in the backlog and a new accept
      // fails again at once, so re-arming now would spin a core and flood the log. Wait 100 ms instead, and log
      // once a second.
      if (once_a_second(last_accept_error_)) log::http()->warn("accept: {} (retrying every 100 ms)", ec.message());
      retry_.expires_after(std::chrono::milliseconds(100));
      retry_.async_wait([self = shared_from_this()](beast::error_code wait_ec) {
        if (!wait_ec) self->accept();
      });
      return;
    } else {
      // Frames are latency-bound: without TCP_NODELAY, Nagle plus the peer's delayed ACK add ~40 ms to a
      // small write that follows another.
      beast::error_code nodelay_ec;
      socket.set_option(tcp::no_delay(true), nodelay_ec);
      // A write completes once the kernel has taken its bytes, and sessions are paced on that (the next frame is
      // rendered when the last one was written). Without a limit the kernel takes up to tcp_wmem's 4 MiB for a
      // slow link, hundreds of interactive frames of latency; with TCP_NOTSENT_LOWAT a write waits until less
      // than kSendLowat is still unsent, so pacing follows what the network really carries.
      const int lowat = kSendLowat;
      if (::setsockopt(socket.native_handle(), IPPROTO_TCP, TCP_NOTSENT_LOWAT, &lowat, sizeof(lowat)) != 0)
        log::http()->debug("TCP_NOTSENT_LOWAT not set: {}", std::strerror(errno));
      if (open_->load() >= service_.config().max_connections) {
        // Over --max-connections: closed at once, so a flood of idle connections cannot take every descriptor.
        if (once_a_second(last_refusal_log_))
          log::http()->warn("connection refused: {} open (--max-connections)", open_->load());
        beast::error_code ignored;
        socket.close(ignored);
      } else {
        std::make_shared<HttpConnection>(std::move(socket), service_, std::make_shared<ConnectionSlot>(open_))->run();
      }
    }
    accept();
  }

  net::io_context& ioc_;
  tcp::acceptor acceptor_;
  net::steady_timer retry_;  ///< the accept after a failed one
  std::chrono::steady_clock::time_point last_accept_error_{};
  std::chrono::steady_clock::time_point last_refusal_log_{};
  Service& service_;
  std::shared_ptr<std::atomic<int>> open_ = std::make_shared<std::atomic<int>>(0);  ///< connections alive
};

}  // namespace

int run_server(const ServerConfig& config) {
  const int io_threads = std::max(1, config.io_threads);
  beast::error_code ec;
  const auto address = net::ip::make_address(config.listen_host, ec);
  if (ec) throw std::invalid_argument("--listen: '" + config.listen_host + "' is not an IP address");
  if (config.listen_port < 0 || config.listen_port > 65535)
    throw std::invalid_argument("--listen: port " + std::to_string(config.listen_port) + " is outside 0..65535");
  // Teardown runs in the reverse order of these: the listener, then the io_context, then the Service. Destroying
  // the io_context destroys the handlers still pending (a WebSocket read, an HTTP render's hang-up watch), and
  // with them the last references to connections and sessions, whose destructors call the Service (a session
  // gives back its slot and closes its scheduler session): so the Service must still be there.
  std::unique_ptr<Service> service_holder;
  net::io_context ioc{io_threads};
  tcp::acceptor acceptor = bind_acceptor(ioc, tcp::endpoint{address, static_cast<unsigned short>(config.listen_port)});
  service_holder = std::make_unique<Service>(config);
  Service& service = *service_holder;
  auto listener = std::make_shared<Listener>(ioc, std::move(acceptor), service);
  listener->run();
  const unsigned short port = listener->port();
  if (!config.port_file.empty()) {
    // Written then renamed, so a reader never sees a half-written number.
    const std::string tmp = config.port_file + ".tmp";
    std::ofstream(tmp) << port << "\n";
    std::rename(tmp.c_str(), config.port_file.c_str());
  }
  const std::string host = config.listen_host.find(':') != std::string::npos ? "[" + config.listen_host + "]" : config.listen_host;
  log::http()->info("listening: http://{}:{}/", host, port);
  std::printf("isowave: serving on http://%s:%u/%s\n", host.c_str(), port,
              config.token.empty() ? "" : "?token=<your token>");
  std::fflush(stdout);

  // SIGINT, or a second signal: stop now (stop accepting, cancel frames, close every WebSocket with 1001, let
  // writes drain, exit 0). SIGTERM: drain first (Service::drain; also POST /api/admin/drain), then stop once no
  // session or HTTP render is left or after --drain-timeout. The listener goes on accepting while draining, so
  // that health checks see 503 `draining` and new sessions get a 503 the proxy retries elsewhere.
  // The signal handler and the drain watch may run on different socket threads.
  std::atomic<bool> stopping{false};
  auto stop_now = [&](const char* why) {
    if (stopping.exchange(true)) return;
    log::http()->info("shutdown: {}", why);
    listener->stop();
    service.shutdown();
    // Close frames and last responses get a moment to go out; then the loop ends whatever is left.
    auto timer = std::make_shared<net::steady_timer>(ioc, std::chrono::milliseconds(300));
    timer->async_wait([&ioc, timer](beast::error_code) { ioc.stop(); });
  };
  net::signal_set signals(ioc, SIGINT, SIGTERM);
  std::function<void(beast::error_code, int)> on_signal = [&](beast::error_code signal_ec, int sig) {
    if (signal_ec) return;
    log::http()->info("signal {}", sig);
    if (sig == SIGTERM && !service.draining()) {
      service.drain("SIGTERM");
      signals.async_wait(on_signal);  // a second signal stops at once
    } else {
      stop_now(sig == SIGTERM ? "a second SIGTERM while draining" : "SIGINT");
    }
  };
  signals.async_wait(on_signal);
  // Once a drain begins (SIGTERM or the admin API), polled until it ends: 50 ms adds little to a drain that
  // waits for renders, and nothing wakes up while the server is not draining.
  net::steady_timer drain_watch(ioc);
  std::function<void(beast::error_code)> watch = [&](beast::error_code wait_ec) {
    if (wait_ec || stopping.load()) return;
    if (service.drained()) return stop_now("drained");
    if (service.drain_elapsed_s() >= config.drain_timeout_s) return stop_now("--drain-timeout reached");
    drain_watch.expires_after(std::chrono::milliseconds(50));
    drain_watch.async_wait(watch);
  };
  service.on_drain([&] { net::post(ioc, [&] { watch({}); }); });

  std::vector<std::thread> threads;
  for (int i = 1; i < io_threads; ++i) threads.emplace_back([&ioc] { ioc.run(); });
  ioc.run();
  for (auto& t : threads) t.join();
  log::http()->info("shutdown: done");
  return 0;
}

}  // namespace iso::server
