#pragma once
// TcpSession: a Peer on one accepted TCP connection (a SessionPeer, session_peer.hpp), with a
// reader and a writer coroutine, as in the Asio chat example: one write in flight;
// operation_aborted means shutdown; any other error closes this session only. Its outgoing
// messages wait in an OutboundQueue
// (outbound_queue.hpp: responses and events bounded by max_pending_events and
// max_pending_bytes, past which the client is told SLOW_CONSUMER and disconnected after a
// grace to flush the goodbye; telemetry conflated). When nothing else is on the way to the
// client (the usual case for a client that keeps up) a beat is written at once with one
// non-blocking send, with no wake-up of the writer.
// A connection that sends no Hello within hello_timeout_s, or leaves a wire frame half-sent
// for frame_timeout_s, is told why and closed; one whose client reads nothing while output
// waits (a write not done within unread_timeout_s) is closed. With the gateway's MemoryBudget
// its unread output and its half-read frame count toward limits.max_total_pending_bytes, and
// the budget may shed it (SLOW_CONSUMER).
//
// With a TLS context (listen.tls) the session first completes a TLS handshake, within the
// Hello's deadline, and every byte goes through it. A client that opens with anything but a
// TLS handshake record is told so in a plain-text Goodbye and closed. A TLS record begun and
// left unfinished (its bytes reach OpenSSL, no plaintext reaches the session) is bounded by
// frame_timeout_s as a half-sent frame is: a watch every frame_timeout_s / 4 asks OpenSSL
// whether it holds part of a record (SSL_has_pending).

// <utility> first, in its own block so that clang-format keeps it there: Asio 1.74's
// awaitable.hpp uses std::exchange without including it.
#include <utility>

#include <boost/asio.hpp>
#include <boost/asio/ssl.hpp>
#include <chrono>
#include <memory>

#include "braccio/server/session_peer.hpp"

namespace braccio::gateway {

class TcpSession final : public SessionPeer, public std::enable_shared_from_this<TcpSession> {
 public:
  /// `tls` null: plain TCP. Otherwise it must outlive the session.
  TcpSession(boost::asio::ip::tcp::socket socket, RequestHandler& handler, std::uint64_t id,
             Limits limits, boost::asio::ssl::context* tls = nullptr,
             const std::shared_ptr<MemoryBudget>& budget = nullptr);

  /// Starts the reader and the writer.
  void start();

  void push_telemetry(const WireFrame& frame) override;
  void goodbye(const v1::Error& reason) override { queue_goodbye(reason); }

 private:
  std::shared_ptr<SessionPeer> shared_peer() override { return shared_from_this(); }
  void close_connection() override;
  boost::asio::awaitable<void> reader();
  /// The TLS handshake; false (the session closed) if it failed or was no TLS at all.
  boost::asio::awaitable<bool> handshake();
  boost::asio::awaitable<void> writer();
  /// (Re)arms the one deadline that applies now: the Hello's, or the half-read frame's.
  void update_deadline(bool mid_frame);
  void on_deadline();
  /// Over TLS, every frame_timeout_s / 4: a record begun arms the frame deadline.
  void watch_tls_record();
  void reply(const v1::ServerMessage& m) { send(wire_frame_of(m)); }

  boost::asio::ip::tcp::socket socket_;
  std::unique_ptr<boost::asio::ssl::stream<boost::asio::ip::tcp::socket&>> tls_;
  boost::asio::steady_timer deadline_;
  boost::asio::steady_timer tls_watch_;
  bool mid_frame_ = false;   // the wire frame decoder holds part of a frame
  bool mid_record_ = false;  // OpenSSL holds part of a record (seen by watch_tls_record)
  enum class Deadline { kNone, kHello, kFrame } deadline_kind_ = Deadline::kNone;
  std::chrono::steady_clock::time_point hello_by_;
  WireFrame partial_;  // a frame the socket took in part
  std::size_t partial_offset_ = 0;
};

}  // namespace braccio::gateway
