#pragma once
// What the Mega backend reports of its link, beside the arm: the wording of the firmware's
// refusals, and the link-health totals of every state (the host's end, the firmware's counters,
// links lost, how far ahead the stream runs), kept across reconnections.

#include <climits>
#include <cstdint>
#include <string>

#include "braccio/backends/backend.hpp"
#include "braccio_fw/host_link.h"

namespace braccio::gateway {

/// A setpoint_refused for the setpoint `seq`, for a person: "the firmware refused setpoint 12
/// (frame 340): M2 would step 4.00 deg where 2.50 deg is allowed".
std::string refusal_text(const fw::Message& setpoint_refused, std::uint64_t seq);

class LinkTotals {
 public:
  /// The firmware's counters reply (its totals since boot).
  void on_counters(const fw::Message& counters);
  /// A status's queue depth: the setpoints queued on the firmware, not yet played.
  void on_queue_depth(std::int32_t depth);
  void on_link_lost() { ++reconnects_; }
  std::uint32_t reconnects() const { return reconnects_; }

  /// The health a state carries. `host`: the connection's link, if there is one (its totals
  /// are kept for the states while there is none).
  LinkHealth health(const fw::HostLink* host, bool connected);
  /// One log line of the totals (at a lost link and at stop).
  void log(const fw::HostLink* host) const;

 private:
  fw::HostLink::Health host_totals_;       // the last connection's, while there is none
  std::uint32_t firmware_bad_blocks_ = 0;  // the firmware's counters, since its boot
  std::uint32_t firmware_refused_ = 0;
  std::uint32_t firmware_late_ = 0;
  std::uint32_t setpoints_ahead_ = 0;  // its queue depth at the last status
  std::uint32_t reconnects_ = 0;
  std::int32_t depth_min_ = INT32_MAX;  // the firmware's queue depth seen while streaming
  std::int32_t depth_max_ = 0;
};

}  // namespace braccio::gateway
