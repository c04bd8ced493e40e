#pragma once
// OutboundQueue: what one peer (a TCP session or a WebSocket peer) has yet to write, of two
// kinds:
//   - responses and job events, kept in order up to a bound in messages and in bytes; a push
//     past either is refused; the peer then drops what is pending (clear_events()) and says
//     goodbye with slow_consumer_error(): the client fell too far behind to be served;
//   - telemetry, conflated: one slot, the latest beat wins, so a slow reader costs nothing.
// A Goodbye is appended past the bound: it is always the last message. With an account of the
// gateway's MemoryBudget (memory_budget.hpp) it reports its events' bytes there, as the last
// thing each change does: the budget may shed the peer from within it. Not thread-safe: the
// io thread's alone.

#include <cstddef>
#include <deque>

#include "braccio/server/memory_budget.hpp"
#include "braccio/server/peer.hpp"

namespace braccio::gateway {

class OutboundQueue {
 public:
  struct Bounds {
    std::size_t max_events = 1024;
    std::size_t max_bytes = 8 << 20;
  };

  explicit OutboundQueue(Bounds bounds) : bounds_(bounds) {}
  /// Where the events' bytes are reported (null: nowhere), with those popped and being
  /// written (set_in_flight); it must outlive the queue's use.
  void set_account(MemoryBudget::Account* account) { account_ = account; }
  /// The bytes the peer's writer holds in a write not yet done (0 when none).
  void set_in_flight(std::size_t bytes) {
    in_flight_bytes_ = bytes;
    report();
  }

  /// Appends a response or an event; false (and `frame` is not kept) past a bound.
  [[nodiscard]] bool push(WireFrame frame);
  void clear_events();
  /// Appends `frame` whatever the bounds (a Goodbye) and drops the telemetry.
  void push_last(WireFrame frame);
  /// Replaces the telemetry beat not yet written.
  void set_telemetry(WireFrame frame) { telemetry_ = std::move(frame); }
  void drop_telemetry() { telemetry_.reset(); }

  bool empty() const { return events_.empty() && !telemetry_; }
  bool has_events() const { return !events_.empty(); }
  bool has_telemetry() const { return static_cast<bool>(telemetry_); }
  std::size_t event_count() const { return events_.size(); }
  std::size_t event_bytes() const { return event_bytes_; }

  /// The oldest event (has_events() must hold).
  WireFrame pop_event();
  /// The telemetry beat, leaving the slot empty (has_telemetry() must hold).
  WireFrame pop_telemetry();
  /// The next thing to write: the events in order, then the telemetry.
  WireFrame pop() { return has_events() ? pop_event() : pop_telemetry(); }

  /// The Goodbye's reason after a refused push, naming both bounds.
  v1::Error slow_consumer_error() const;

 private:
  void report() {
    if (account_) account_->set_output(event_bytes_ + in_flight_bytes_);
  }

  Bounds bounds_;
  MemoryBudget::Account* account_ = nullptr;
  std::deque<WireFrame> events_;
  std::size_t event_bytes_ = 0;
  std::size_t in_flight_bytes_ = 0;
  WireFrame telemetry_;
};

}  // namespace braccio::gateway
