#pragma once
// The gateway's web port (Boost.Beast): HTTP for the page's static files and, at /api, a
// WebSocket carrying the TCP API's messages, one ClientMessage or ServerMessage per binary
// WebSocket message (no length prefix inside).
//
// HttpSession: one accepted connection before (or without) an upgrade. It serves GET of
// files under the web root (never outside it) and /arm.urdf (the config's arm), and hands a
// WebSocket upgrade of /api to the server, which makes it a WebSocketPeer. Before either, the
// request's Host must be this gateway's (else 421) and an upgrade's Origin the page's own
// (else 403), as web_access.hpp says; every response carries kWebSecurityHeaders.
//
// WebSocketPeer: a Peer with the semantics of a TcpSession (tcp_session.hpp), the same
// SessionPeer (session_peer.hpp): the same OutboundQueue (responses and job events kept in order up
// to max_pending_events and max_pending_bytes, telemetry conflated), a Hello due within
// hello_timeout_s, a Goodbye as the last message, then a close frame. A message over
// max_frame_bytes is refused by Beast itself (close code 1009), a text message with a Goodbye
// MALFORMED_FRAME and close code 1003.
//
// A message begun must end within frame_timeout_s, as a TCP client's wire frame must, else a
// Goodbye MALFORMED_FRAME naming the key and close code 1008. Begun is Beast's
// is_message_done() false: from its first frame's header on, whether or not any payload came
// (a header alone is seen within frame_timeout_s / 4, the watch's period), across continuation
// frames. Only a message whose frames so far are all empty and not final goes unseen (Beast
// reports nothing then); it holds no data and is kept as an idle client is. After that Goodbye
// the client's answers go into the half-sent payload, so the close ends by slow_client_grace_s.
// Between messages a client silent for frame_timeout_s is pinged, and closed when silent for
// twice that; within a message no ping is sent (a client stuck there would send its pong as
// payload). The peer pings itself: Beast's idle timer, firing as the close frame went out,
// closed the socket under the Goodbye.
//
// A message not written within unread_timeout_s (the page reads nothing while output waits)
// closes it. With the gateway's MemoryBudget, its unread output and a message half read count
// toward limits.max_total_pending_bytes, and the budget may shed it (SLOW_CONSUMER).
//
// Both run over a WebStream (web_stream.hpp), plain or TLS (https and wss, the TCP port's
// listen.tls certificate, the handshake within the HTTP request's timeout).

// <utility> first, in its own block so that clang-format keeps it there: Asio 1.74's
// awaitable.hpp uses std::exchange without including it.
#include <utility>

#include <boost/asio.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <chrono>
#include <deque>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <string_view>

#include "braccio/server/auth.hpp"
#include "braccio/server/metrics.hpp"
#include "braccio/server/session_peer.hpp"
#include "braccio/server/web_access.hpp"
#include "braccio/server/web_stream.hpp"

namespace braccio::gateway {

using HttpRequest = boost::beast::http::request<boost::beast::http::string_body>;

/// Where the WebSocket API is upgraded.
inline constexpr std::string_view kWebSocketTarget = "/api";

/// The content type of a file served by its extension (.html .js .css .json .png .svg .urdf),
/// or empty for a file of any other kind (not served).
std::string_view web_content_type(const std::filesystem::path& file);

/// What GET `target` names: a file to serve, or the status and a text saying why not.
struct StaticLookup {
  boost::beast::http::status status = boost::beast::http::status::ok;
  std::filesystem::path file;     // when status is ok
  std::string_view content_type;  // when status is ok
  std::string error;              // otherwise, for the response's body
};

/// Resolves `target` (an absolute path, query ignored) under `root`: "/" is /index.html, a
/// ".." segment is refused (403), a missing file or one of a type not served is 404, and so is
/// a file whose real path (symbolic links followed) is outside the root.
StaticLookup lookup_static_file(const std::filesystem::path& root, std::string_view target);

class WebSocketPeer final : public SessionPeer, public std::enable_shared_from_this<WebSocketPeer> {
 public:
  WebSocketPeer(WebStream stream, RequestHandler& handler, std::uint64_t id, Limits limits,
                const std::shared_ptr<MemoryBudget>& budget = nullptr);

  /// Completes the upgrade `request` asked for, then starts the reader and the writer.
  void start(HttpRequest request);

  void set_welcomed(const std::string& client_name) override;
  void push_telemetry(const WireFrame& frame) override;
  void goodbye(const v1::Error& reason) override;

 private:
  std::shared_ptr<SessionPeer> shared_peer() override { return this->shared_from_this(); }
  void close_connection() override;
  boost::asio::awaitable<void> run(HttpRequest request);
  boost::asio::awaitable<void> reader();
  boost::asio::awaitable<void> writer();
  void on_message(std::string_view body);
  void say_goodbye(const v1::Error& reason, boost::beast::websocket::close_code code);
  void reply(const v1::ServerMessage& m) { send(wire_frame_of(m)); }
  void on_frame_timeout(std::uint64_t message);
  // Arms the frame deadline for the message in progress, once per message.
  void note_message_begun();
  // Every frame_timeout_s / 4: a message begun without a byte read yet, and the keep-alive.
  void watch();

  boost::beast::websocket::stream<WebStream> ws_;
  boost::beast::websocket::close_code close_code_ = boost::beast::websocket::close_code::normal;
  boost::asio::steady_timer hello_deadline_;
  boost::asio::steady_timer frame_deadline_;  // armed while a message is half read
  boost::asio::steady_timer watch_;
  std::uint64_t messages_read_ = 0;  // messages completed; the one in progress is the next
  bool message_timed_ = false;       // frame_deadline_ is armed for message messages_read_
  bool heard_ = false;               // anything read (a frame, a pong) since the last watch
  int silent_watches_ = 0;           // watches in a row between messages with nothing heard
  bool pinging_ = false;             // a ping is being written
};

struct HttpSessionOptions {
  std::filesystem::path root;       // the static files
  std::filesystem::path arm_urdf;   // served as /arm.urdf
  double request_timeout_s = 10.0;  // to send a request's header and body (and handshake)
  WebAccess access;                 // who may ask (its tls is set from the stream)
  // GET /metrics and /healthz (metrics.hpp) from this snapshot, called on the session's
  // executor (the server's io thread); none: 404.
  std::function<GatewayMetrics()> metrics;
  // auth.tokens: /metrics and /healthz need one of them (any role) as a Bearer token; none
  // configured (an open gateway, on the loopback): no token asked.
  std::vector<AccessToken> tokens;
};

class HttpSession final : public std::enable_shared_from_this<HttpSession> {
 public:
  using Options = HttpSessionOptions;
  /// Takes the connection over once the client asked for the WebSocket API.
  using Upgrade = std::function<void(WebStream stream, HttpRequest request)>;

  /// `stream` over an accepted socket; a TLS one handshakes first (as the server).
  HttpSession(WebStream stream, Options options, Upgrade upgrade);
  void start();

 private:
  boost::asio::awaitable<void> run();
  std::string peer_address();
  /// GET /metrics or /healthz: the snapshot's text, or 401 without a token where one is due.
  boost::beast::http::response<boost::beast::http::string_body> monitoring_response(
      const HttpRequest& request, std::string_view path);

  WebStream stream_;
  Options options_;
  Upgrade upgrade_;
};

}  // namespace braccio::gateway
