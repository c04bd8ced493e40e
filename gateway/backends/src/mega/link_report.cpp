#include "link_report.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cstdio>

namespace braccio::gateway {
namespace {

const char* channel_name(int channel) {
  static const char* names[] = {"", "M1", "M2", "M3", "M4", "M5", "M6"};
  return channel >= 1 && channel <= 6 ? names[channel] : "";
}

}  // namespace

std::string refusal_text(const fw::Message& m, std::uint64_t seq) {
  using A = fw::setpoint_refused_args;
  const int reason = m.args[A::reason];
  const int channel = m.args[A::channel];
  const double value = m.args[A::value];
  const double limit = m.args[A::limit];
  char text[200];
  switch (reason) {
    case fw::kRefusedJointLimit:
      std::snprintf(text, sizeof text, "%s %.2f deg is beyond its limit %.2f deg",
                    channel_name(channel), value / 100.0, limit / 100.0);
      break;
    case fw::kRefusedSpeedLimit:
      std::snprintf(text, sizeof text, "%s would step %.2f deg where %.2f deg is allowed",
                    channel_name(channel), value / 100.0, limit / 100.0);
      break;
    case fw::kRefusedFloorGuard:
      std::snprintf(text, sizeof text,
                    "the floor guard: the lowest point at %.1f mm is under %.1f mm", value / 10.0,
                    limit / 10.0);
      break;
    case fw::kRefusedLate:
      std::snprintf(text, sizeof text, "late: frame %.0f, the first allowed was %.0f", value,
                    limit);
      break;
    case fw::kRefusedOutOfOrder:
      std::snprintf(text, sizeof text, "out of order: frame %.0f, the first allowed was %.0f",
                    value, limit);
      break;
    case fw::kRefusedQueueFull:
      std::snprintf(text, sizeof text, "the firmware's queue is full (%.0f of %.0f)", value, limit);
      break;
    case fw::kRefusedHeld:
      std::snprintf(text, sizeof text, "the firmware holds the arm (flags %.0f)", value);
      break;
    default:
      std::snprintf(text, sizeof text, "reason %d", reason);
  }
  return "the firmware refused setpoint " + std::to_string(seq) + " (frame " +
         std::to_string(static_cast<std::uint32_t>(m.args[A::frame])) + "): " + text;
}

void LinkTotals::on_counters(const fw::Message& m) {
  using A = fw::counters_args;
  firmware_bad_blocks_ = static_cast<std::uint32_t>(m.args[A::bad_blocks]);
  firmware_refused_ = static_cast<std::uint32_t>(m.args[A::refused_setpoints]);
  firmware_late_ = static_cast<std::uint32_t>(m.args[A::late_frames]);
}

void LinkTotals::on_queue_depth(std::int32_t depth) {
  setpoints_ahead_ = static_cast<std::uint32_t>(std::max(depth, 0));
  if (depth > 0) {  // how far ahead the stream is, in setpoints queued on the firmware
    depth_max_ = std::max(depth_max_, depth);
    depth_min_ = std::min(depth_min_, depth);
  }
}

LinkHealth LinkTotals::health(const fw::HostLink* host, bool connected) {
  if (host) host_totals_ = host->health();
  LinkHealth link;
  link.round_trip_s = host_totals_.last_rtt_s;
  link.blocks_sent = host_totals_.blocks_sent;
  link.retransmitted = host_totals_.retransmitted;
  link.naks = host_totals_.naks;
  link.host_bad_blocks = host_totals_.bad_blocks;
  link.firmware_bad_blocks = firmware_bad_blocks_;
  link.reconnects = reconnects_;
  link.refused_setpoints = firmware_refused_;
  link.late_setpoints = firmware_late_;
  link.setpoints_ahead = connected ? setpoints_ahead_ : 0;
  link.connected = connected;
  return link;
}

void LinkTotals::log(const fw::HostLink* host) const {
  const fw::HostLink::Health& h = host ? host->health() : host_totals_;
  spdlog::info(
      "mega: link health: round trip {:.1f} ms, {} blocks sent, {} retransmitted, {} NAKs, {} "
      "bad blocks from the firmware, {} seen by it, {} links lost; while streaming the "
      "firmware held {}..{} setpoints ahead",
      h.last_rtt_s * 1e3, h.blocks_sent, h.retransmitted, h.naks, h.bad_blocks,
      firmware_bad_blocks_, reconnects_, depth_min_ == INT32_MAX ? 0 : depth_min_, depth_max_);
}

}  // namespace braccio::gateway
