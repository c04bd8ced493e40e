// The web port's WebSocket API: WebSocketPeer, Beast's WebSocket stream over a WebStream.
#include "braccio/server/web_session.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <array>
#include <optional>

#include "braccio/api/error.hpp"

namespace braccio::gateway {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using asio::ip::tcp;

namespace {

// A WireFrame is a varint length, then the message: a WebSocket message carries the message
// alone (its own framing says where it ends).
asio::const_buffer message_of(const std::string& frame) {
  std::size_t prefix = 0;
  while (prefix < frame.size() && (static_cast<unsigned char>(frame[prefix]) & 0x80u) != 0)
    ++prefix;
  ++prefix;  // the varint's last byte
  return asio::buffer(frame) + std::min(prefix, frame.size());
}

}  // namespace

WebSocketPeer::WebSocketPeer(WebStream stream, RequestHandler& handler, std::uint64_t id,
                             Limits limits, const std::shared_ptr<MemoryBudget>& budget)
    : SessionPeer(stream.tcp().socket(), handler, id, limits, budget, "web session"),
      ws_(std::move(stream)),
      hello_deadline_(ws_.get_executor()),
      frame_deadline_(ws_.get_executor()),
      watch_(ws_.get_executor()) {
  // The peer's own timers bound it; the HTTP request's expiry must not end it later.
  ws_.next_layer().tcp().expires_never();
  // Beast's idle timeout stays off: watch() pings, and only between messages. (Beast's timer
  // times out at once if it fires while the close frame is written, cutting the Goodbye off.)
  websocket::stream_base::timeout timeouts =
      websocket::stream_base::timeout::suggested(beast::role_type::server);
  timeouts.idle_timeout = websocket::stream_base::none();
  timeouts.keep_alive_pings = false;
  ws_.set_option(timeouts);
  // Called within the reader's read, which holds the peer.
  ws_.control_callback([this](websocket::frame_type, beast::string_view) { heard_ = true; });
  ws_.read_message_max(limits_.max_frame_bytes);
  ws_.binary(true);
}

void WebSocketPeer::start(HttpRequest request) {
  auto self = shared_from_this();
  // The Hello is due from the connection's upgrade on, as a TCP client's from its connect.
  hello_deadline_.expires_after(steady_seconds(limits_.hello_timeout_s));
  hello_deadline_.async_wait([self](boost::system::error_code ec) {
    if (ec || self->welcomed_ || self->closed_ || self->closing_) return;
    spdlog::info("web session {} ({}): no Hello in time, closing", self->id_, self->name_);
    self->goodbye(make_error(v1::HELLO_REQUIRED,
                             "no Hello within " + std::to_string(self->limits_.hello_timeout_s) +
                                 " s of connecting (limits.hello_timeout_s): the connection is "
                                 "closed"));
  });
  asio::co_spawn(
      ws_.get_executor(),
      [self, r = std::move(request)]() mutable { return self->run(std::move(r)); }, asio::detached);
}

void WebSocketPeer::set_welcomed(const std::string& client_name) {
  SessionPeer::set_welcomed(client_name);
  hello_deadline_.cancel();
}

void WebSocketPeer::push_telemetry(const WireFrame& frame) {
  if (closed_ || closing_) return;
  // WebSocket framing allows no partial non-blocking write: the writer always writes it.
  queue_telemetry(frame);
}

void WebSocketPeer::goodbye(const v1::Error& reason) {
  say_goodbye(reason, websocket::close_code::normal);
}

void WebSocketPeer::say_goodbye(const v1::Error& reason, websocket::close_code code) {
  if (closed_ || closing_) return;
  close_code_ = code;
  queue_goodbye(reason);
}

void WebSocketPeer::close_connection() {
  boost::system::error_code ec;
  tcp::socket& socket = ws_.next_layer().tcp().socket();
  socket.shutdown(tcp::socket::shutdown_both, ec);
  socket.close(ec);
  hello_deadline_.cancel();
  frame_deadline_.cancel();
  watch_.cancel();
}

// g++ 12 reports Asio's coroutine frame allocator (unsized new, sized delete) as mismatched
// (GCC PR middle-end/109224), as in tcp_session.cpp.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
#endif

asio::awaitable<void> WebSocketPeer::run(HttpRequest request) {
  auto self = shared_from_this();
  boost::system::error_code ec;
  co_await ws_.async_accept(request, asio::redirect_error(asio::use_awaitable, ec));
  if (ec) {
    spdlog::debug("web session {} ({}): handshake: {}", id_, name_, ec.message());
    close();
    co_return;
  }
  watch();
  asio::co_spawn(
      ws_.get_executor(), [self] { return self->writer(); }, asio::detached);
  co_await reader();
}

asio::awaitable<void> WebSocketPeer::reader() {
  auto self = shared_from_this();
  beast::flat_buffer buffer;
  try {
    while (!closed_) {
      buffer.clear();
      // Piece by piece (a limit of 0 is none: each read ends with the payload bytes at hand),
      // so that a message begun is bounded as a TCP wire frame is. A read ends with payload
      // only: a header alone is seen by watch().
      do {
        co_await ws_.async_read_some(buffer, 0, asio::use_awaitable);
        heard_ = true;
        if (!ws_.is_message_done()) note_message_begun();
        if (account_) account_->set_input(buffer.capacity());
      } while (!ws_.is_message_done() && !closed_);
      ++messages_read_;
      message_timed_ = false;
      frame_deadline_.cancel();
      // After a Goodbye nothing more is handled; the reads go on to receive the close frame.
      if (closing_ || closed_) continue;
      if (ws_.got_text()) {
        spdlog::info("web session {} ({}): a text message, closing", id_, name_);
        say_goodbye(make_error(v1::MALFORMED_FRAME,
                               "a text WebSocket message is not served: send each "
                               "braccio.v1.ClientMessage as one binary message; the connection "
                               "is closed"),
                    websocket::close_code::unknown_data);
        continue;
      }
      const auto data = buffer.cdata();
      on_message(std::string_view(static_cast<const char*>(data.data()), data.size()));
      // An idle page keeps no large buffer.
      if (buffer.capacity() > (64u << 10)) {
        buffer.clear();
        buffer.shrink_to_fit();
      }
      if (account_) account_->set_input(buffer.capacity());
    }
  } catch (const boost::system::system_error& e) {
    if (e.code() == websocket::error::message_too_big) {
      spdlog::info("web session {} ({}): a message over {} bytes, closed (1009)", id_, name_,
                   limits_.max_frame_bytes);
    } else if (e.code() != asio::error::operation_aborted && e.code() != websocket::error::closed &&
               e.code() != asio::error::eof) {
      spdlog::debug("web session {} ({}): read: {}", id_, name_, e.code().message());
    }
  } catch (const std::exception& e) {
    spdlog::error("web session {} ({}): closed: {}", id_, name_, e.what());
  }
  close();
}

void WebSocketPeer::note_message_begun() {
  if (message_timed_ || closed_ || closing_) return;
  message_timed_ = true;
  auto self = shared_from_this();
  const std::uint64_t message = messages_read_;
  frame_deadline_.expires_after(steady_seconds(limits_.frame_timeout_s));
  frame_deadline_.async_wait([self, message](boost::system::error_code ec) {
    if (!ec) self->on_frame_timeout(message);
  });
}

void WebSocketPeer::watch() {
  if (closed_ || closing_) return;
  auto self = shared_from_this();
  if (!ws_.is_message_done()) {
    // Within a message: the frame deadline bounds it (Beast may hold its header alone).
    note_message_begun();
    silent_watches_ = 0;
  } else if (heard_) {
    silent_watches_ = 0;
  } else if (++silent_watches_ >= 8) {
    spdlog::info("web session {} ({}): silent for {} s, a ping unanswered: closing", id_, name_,
                 2 * limits_.frame_timeout_s);
    close();
    return;
  } else if (silent_watches_ >= 4 && !pinging_) {
    // Silent for frame_timeout_s: a live client answers a ping.
    pinging_ = true;
    ws_.async_ping({}, [self](boost::system::error_code) { self->pinging_ = false; });
  }
  heard_ = false;
  watch_.expires_after(steady_seconds(limits_.frame_timeout_s / 4));
  watch_.async_wait([self](boost::system::error_code ec) {
    if (!ec) self->watch();
  });
}

void WebSocketPeer::on_frame_timeout(std::uint64_t message) {
  // A deadline that had fired as its message ended is not the next message's.
  if (closed_ || closing_ || message != messages_read_) return;
  spdlog::info("web session {} ({}): a message left half-sent, closing", id_, name_);
  say_goodbye(make_error(v1::MALFORMED_FRAME, "a WebSocket message was left half-sent for " +
                                                  std::to_string(limits_.frame_timeout_s) +
                                                  " s (limits.frame_timeout_s): the connection "
                                                  "is closed"),
              websocket::close_code::policy_error);
}

void WebSocketPeer::on_message(std::string_view body) {
  v1::ClientMessage m;
  if (!m.ParseFromArray(body.data(), static_cast<int>(body.size()))) {
    spdlog::info("web session {} ({}): malformed message of {} bytes", id_, name_, body.size());
    v1::ServerMessage out;
    *out.mutable_error() =
        make_error(v1::MALFORMED_FRAME, "a message of " + std::to_string(body.size()) +
                                            " bytes is not a braccio.v1.ClientMessage; it was "
                                            "ignored");
    reply(out);
    return;
  }
  handle_request(m);
}

asio::awaitable<void> WebSocketPeer::writer() {
  auto self = shared_from_this();
  try {
    while (!closed_) {
      if (outbound_.empty()) {
        boost::system::error_code ec;
        if (closing_) {
          // The Goodbye is written: the close frame follows it, then the socket goes.
          co_await ws_.async_close(close_code_, asio::redirect_error(asio::use_awaitable, ec));
          // The client ended its TLS (close_notify) with no close frame Beast could read (it
          // went into a half-sent message's payload): end ours too, or it sees a truncation.
          if (ec == asio::error::eof && ws_.next_layer().is_tls())
            co_await ws_.next_layer().async_shutdown(asio::redirect_error(asio::use_awaitable, ec));
          close();
          break;
        }
        co_await signal_.async_wait(asio::redirect_error(asio::use_awaitable, ec));
        continue;
      }
      const WireFrame next = outbound_.pop();
      begin_write(next->size(), "page");
      co_await ws_.async_write(message_of(*next), asio::use_awaitable);
      end_write();
    }
  } catch (const boost::system::system_error& e) {
    if (e.code() != asio::error::operation_aborted) {
      spdlog::debug("web session {} ({}): write: {}", id_, name_, e.code().message());
    }
    close();
  } catch (const std::exception& e) {
    spdlog::error("web session {} ({}): closed: {}", id_, name_, e.what());
    close();
  }
}

#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif

}  // namespace braccio::gateway
