#pragma once
// Peer: one connected client as the hub and the dispatcher see it, whatever carries its bytes
// (a TCP session now; a WebSocket peer or a recorder implements the same). Everything it is
// given is an encoded wire frame of one ServerMessage, shared between the peers it goes to.
// Called on the io thread only.

#include <cstdint>
#include <memory>
#include <string>

#include "braccio/api.hpp"

namespace braccio::gateway {

using WireFrame = std::shared_ptr<const std::string>;

class Peer {
 public:
  virtual ~Peer() = default;

  virtual std::uint64_t id() const = 0;
  /// The client's name from its Hello, or its address before (and if it gave none).
  virtual const std::string& name() const = 0;
  virtual const std::string& address() const = 0;
  virtual bool welcomed() const = 0;
  virtual void set_welcomed(const std::string& client_name) = 0;
  virtual bool closed() const = 0;

  /// A response or a job event: delivered in order; a peer that falls too far behind is told
  /// SLOW_CONSUMER and disconnected.
  virtual void send(WireFrame frame) = 0;
  /// A telemetry beat: conflated (the latest wins), so a slow reader costs nothing.
  virtual void push_telemetry(const WireFrame& frame) = 0;
  /// Drops a beat not yet written (on unsubscribe).
  virtual void drop_telemetry() = 0;
  /// Sends `reason` as a Goodbye, then closes once it is written (or after a grace).
  virtual void goodbye(const v1::Error& reason) = 0;
  virtual void close() = 0;
};

/// What a peer calls with each request it reads, and once when it has closed.
class RequestHandler {
 public:
  virtual ~RequestHandler() = default;
  virtual void handle(Peer& peer, const v1::ClientMessage& message) = 0;
  virtual void closed(Peer& peer) = 0;
};

/// The wire frame of one message.
WireFrame wire_frame_of(const v1::ServerMessage& message);

}  // namespace braccio::gateway
