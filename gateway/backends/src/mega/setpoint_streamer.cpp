#include "braccio/backends/mega/setpoint_streamer.hpp"

#include <algorithm>
#include <cmath>

namespace braccio::gateway {
namespace {

std::size_t payload_bytes(const std::vector<std::vector<std::int32_t>>& messages) {
  std::size_t n = 0;
  std::uint8_t scratch[fw::kVlqMaxBytes];
  for (const auto& m : messages) {
    for (std::int32_t v : m) n += fw::vlq_encode(v, scratch);
  }
  return n;
}

}  // namespace

std::vector<std::vector<std::int32_t>> SetpointStreamer::next_block(std::deque<Setpoint>& pending,
                                                                    double now_frame,
                                                                    const fw::HostLink& link) {
  std::vector<std::vector<std::int32_t>> block;
  std::size_t taken = 0;
  while (taken < pending.size() && taken < kSetpointsPerBlock) {
    if (!stamping_ || static_cast<double>(next_stamp_) < now_frame + kMinLeadFrames) {
      next_stamp_ =
          static_cast<std::uint32_t>(std::floor(now_frame)) + start_lead_frames(link.health());
      stamping_ = true;
    }
    const std::uint32_t stamp = next_stamp_ + static_cast<std::uint32_t>(taken);
    if (static_cast<double>(stamp) > now_frame + kMaxLeadFrames) break;
    block.push_back(fw::queue_setpoint_message(stamp, pending[taken].servo_deg));
    if (!link.can_send(payload_bytes(block))) {
      block.pop_back();
      break;
    }
    ++taken;
  }
  for (std::size_t i = 0; i < taken; ++i)
    stamped_.emplace(next_stamp_ + static_cast<std::uint32_t>(i), pending[i]);
  pending.erase(pending.begin(), pending.begin() + static_cast<long>(taken));
  next_stamp_ += static_cast<std::uint32_t>(taken);
  return block;
}

SetpointStreamer::Progress SetpointStreamer::on_status(std::uint32_t frame,
                                                       std::uint32_t last_played_frame) {
  Progress progress;
  while (!stamped_.empty() && stamped_.begin()->first <= frame) {
    const auto& [stamp, sp] = *stamped_.begin();
    if (stamp <= last_played_frame) {
      progress.played.push_back(sp);
    } else {
      progress.dropped = "the firmware dropped setpoint " + std::to_string(sp.seq) + " (frame " +
                         std::to_string(stamp) + "): it was still queued when its frame passed";
    }
    stamped_.erase(stamped_.begin());
  }
  return progress;
}

std::optional<std::uint64_t> SetpointStreamer::on_refused(std::uint32_t frame) {
  const auto it = stamped_.find(frame);
  if (it == stamped_.end()) return std::nullopt;
  const std::uint64_t seq = it->second.seq;
  stamped_.erase(it);
  return seq;
}

void SetpointStreamer::restart() {
  stamped_.clear();
  stamping_ = false;
}

int SetpointStreamer::start_lead_frames(const fw::HostLink::Health& h) {
  // The block's round trip, the frame clock's uncertainty (a status is up to a frame old, and
  // the frame under way is taken) and the retransmissions the line needs: one round of NAK or
  // timeout on a clean line, three on one that loses blocks. A line that loses blocks shows NAKs
  // and bad blocks; resends after a timeout alone come from a busy firmware (a setpoint's checks
  // take ~6 ms), whose blocks did arrive.
  const bool lossy = (h.naks + h.bad_blocks) * 20 > h.blocks_sent;  // over 5 % of the blocks
  const double lead_s = 2.0 * h.last_rtt_s + 2.0 * kFrameS +
                        (lossy ? 3.0 : 1.0) * fw::HostLink::Options{}.retransmit_s;
  const int frames = static_cast<int>(std::ceil(lead_s / kFrameS));
  return std::clamp(frames, kMinStartLeadFrames, kMaxStartLeadFrames);
}

}  // namespace braccio::gateway
