#pragma once
// SessionPeer: what a TCP session (tcp_session.hpp) and a WebSocket peer (web_session.hpp)
// share as Peers of one connection, said once: who the client is (id, address, the name from
// its Hello), the OutboundQueue its writer drains (outbound_queue.hpp) and the wake-up of that
// writer, the slow-consumer road (a refused push: the pending output dropped, then a Goodbye),
// the memory budget's (shed), the Goodbye as the last message with the grace after it, the
// write-stall watch (a write not done within unread_timeout_s closes it), and the order of a
// close. What carries the bytes (the socket, TLS, Beast's framing), the reader and the writer
// coroutines and the deadlines of their own are the session's. The io thread's alone.

// <utility> first, in its own block so that clang-format keeps it there: Asio 1.74's
// awaitable.hpp uses std::exchange without including it.
#include <utility>

#include <boost/asio.hpp>
#include <cstdint>
#include <memory>
#include <string>

#include "braccio/server/memory_budget.hpp"
#include "braccio/server/outbound_queue.hpp"
#include "braccio/server/peer.hpp"

namespace braccio::gateway {

class SessionPeer : public Peer {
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

  std::uint64_t id() const final { return id_; }
  const std::string& name() const final { return name_; }
  const std::string& address() const final { return address_; }
  bool welcomed() const final { return welcomed_; }
  void set_welcomed(const std::string& client_name) override;
  bool closed() const final { return closed_; }
  /// Told goodbye (closing once it is flushed), or closed.
  bool leaving() const { return closing_ || closed_; }
  /// Queued in order; past the queue's bounds the client is told SLOW_CONSUMER and let go.
  void send(WireFrame frame) final;
  void drop_telemetry() final { outbound_.drop_telemetry(); }
  /// Closes the connection (close_connection()), cancels the shared timers, tells the handler.
  void close() final;

 protected:
  /// `socket`: the connection's, read for its address and set no-delay (it may be moved from
  /// afterwards); `kind` names the session in the log ("session", "web session").
  SessionPeer(boost::asio::ip::tcp::socket& socket, RequestHandler& handler, std::uint64_t id,
              Limits limits, const std::shared_ptr<MemoryBudget>& budget, const char* kind);

  /// The session as shared by its owner, kept by the timers' handlers.
  virtual std::shared_ptr<SessionPeer> shared_peer() = 0;
  /// The session's part of close(): its socket and its own timers.
  virtual void close_connection() = 0;

  /// A telemetry beat for the writer (conflated).
  void queue_telemetry(const WireFrame& frame) {
    outbound_.set_telemetry(frame);
    signal_.cancel_one();
  }
  /// Queues `reason` as a Goodbye, the last message; closes after slow_client_grace_s if the
  /// writer has not by then. Nothing if it is leaving already.
  void queue_goodbye(const v1::Error& reason);
  /// Hands `m` to the handler. A throw (a bug, or std::bad_alloc) is told to the client as
  /// INTERNAL, in a response and the Goodbye, and ends this session alone: false then.
  bool handle_request(const v1::ClientMessage& m);
  /// The memory budget's road: the pending output dropped, then a Goodbye saying why.
  void shed(const v1::Error& reason);
  /// A write of `bytes` begins: counted in flight, watched for a stall (`reader` names who
  /// reads nothing in the log: "client", "page"). end_write() when it is done.
  void begin_write(std::size_t bytes, const char* reader);
  void end_write();

  RequestHandler& handler_;
  const std::uint64_t id_;
  const Limits limits_;
  const char* const kind_;
  std::string address_;
  std::string name_;
  bool welcomed_ = false;
  bool closed_ = false;
  bool closing_ = false;
  bool writing_ = false;                            // a write is in flight
  boost::asio::steady_timer signal_;                // wakes the writer
  boost::asio::steady_timer grace_;                 // after the Goodbye
  boost::asio::steady_timer write_stall_;           // armed while a write is in flight
  std::unique_ptr<MemoryBudget::Account> account_;  // before outbound_, which reports to it
  OutboundQueue outbound_;
};

/// A duration in seconds as the steady clock's.
inline std::chrono::steady_clock::duration steady_seconds(double s) {
  return std::chrono::duration_cast<std::chrono::steady_clock::duration>(
      std::chrono::duration<double>(s));
}

}  // namespace braccio::gateway
