#pragma once
// TcpSession: a Peer on one accepted TCP connection, with a reader and a writer coroutine, as
// in the Asio chat example: one write in flight; operation_aborted means shutdown; any other
// error closes this session only. Its outgoing messages wait in an OutboundQueue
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

#include "braccio/server/memory_budget.hpp"
#include "braccio/server/outbound_queue.hpp"
#include "braccio/server/peer.hpp"

namespace braccio::gateway {

class TcpSession final : public Peer, public std::enable_shared_from_this<TcpSession> {
 public:
  struct Limits {
    std::size_t max_frame_bytes = 1 << 20;
    std::size_t max_pending_events = 1024;
    std::size_t max_pending_bytes = 8 << 20;  // responses and events not yet written
    double slow_client_grace_s = 1.0;
    double hello_timeout_s = 10.0;   // no Hello by then: closed
    double frame_timeout_s = 10.0;   // a frame begun and not finished by then: closed
    double unread_timeout_s = 60.0;  // a write (at most 256 KiB) not done by then: closed
  };

  /// `tls` null: plain TCP. Otherwise it must outlive the session.
  TcpSession(boost::asio::ip::tcp::socket socket, RequestHandler& handler, std::uint64_t id,
             Limits limits, boost::asio::ssl::context* tls = nullptr,
             const std::shared_ptr<MemoryBudget>& budget = nullptr);

  /// Starts the reader and the writer.
  void start();

  std::uint64_t id() const override { return id_; }
  const std::string& name() const override { return name_; }
  const std::string& address() const override { return address_; }
  bool welcomed() const override { return welcomed_; }
  void set_welcomed(const std::string& client_name) override;
  bool closed() const override { return closed_; }
  /// Told goodbye (closing once it is flushed), or closed.
  bool leaving() const { return closing_ || closed_; }
  void send(WireFrame frame) override;
  void push_telemetry(const WireFrame& frame) override;
  void drop_telemetry() override { outbound_.drop_telemetry(); }
  void goodbye(const v1::Error& reason) override;
  void close() override;

 private:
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
  /// The memory budget's road: the pending output dropped, then a Goodbye saying why.
  void shed(const v1::Error& reason);

  boost::asio::ip::tcp::socket socket_;
  std::unique_ptr<boost::asio::ssl::stream<boost::asio::ip::tcp::socket&>> tls_;
  RequestHandler& handler_;
  std::uint64_t id_;
  Limits limits_;
  std::string address_;
  std::string name_;
  bool welcomed_ = false;
  bool closed_ = false;
  bool closing_ = false;
  bool writing_ = false;
  boost::asio::steady_timer signal_;
  boost::asio::steady_timer grace_;
  boost::asio::steady_timer deadline_;
  boost::asio::steady_timer tls_watch_;
  boost::asio::steady_timer write_stall_;  // armed while a write is in flight
  bool mid_frame_ = false;                 // the wire frame decoder holds part of a frame
  bool mid_record_ = false;  // OpenSSL holds part of a record (seen by watch_tls_record)
  enum class Deadline { kNone, kHello, kFrame } deadline_kind_ = Deadline::kNone;
  std::chrono::steady_clock::time_point hello_by_;
  std::unique_ptr<MemoryBudget::Account> account_;  // before outbound_, which reports to it
  OutboundQueue outbound_;
  WireFrame partial_;  // a frame the socket took in part
  std::size_t partial_offset_ = 0;
};

}  // namespace braccio::gateway
