#include "braccio_fw/host_link.h"

#include <algorithm>
#include <cmath>

namespace braccio::fw {

std::vector<std::int32_t> queue_setpoint_message(std::uint32_t frame,
                                                 std::span<const double, 6> servo_deg) {
  using A = queue_setpoint_args;
  std::vector<std::int32_t> message(1 + A::kCount);
  message[0] = kMsg_queue_setpoint;
  message[1 + A::frame] = static_cast<std::int32_t>(frame);
  for (std::size_t i = 0; i < servo_deg.size(); ++i)
    message[1 + A::m1_cdeg + i] = static_cast<std::int32_t>(std::lround(servo_deg[i] * 100.0));
  return message;
}

HostLink::HostLink() : HostLink(Options{}) {}
HostLink::HostLink(const Options& options)
    : options_(options), synchronised_(!options.learn_sequence) {}

std::size_t HostLink::unacked_bytes() const {
  std::size_t n = 0;
  for (const auto& u : unacked_) n += u.bytes.size();
  return n;
}

bool HostLink::can_send(std::size_t payload_bytes) const {
  return unacked_.size() < options_.max_unacked &&
         unacked_bytes() + payload_bytes + kBlockMin <= options_.window_bytes;
}

std::vector<std::uint8_t> HostLink::send(const std::vector<std::vector<std::int32_t>>& messages,
                                         double now_s) {
  BlockWriter writer;
  writer.begin();
  for (const auto& m : messages) {
    if (m.empty()) return {};
    encode_message(writer, static_cast<std::uint8_t>(m[0]), m.data() + 1,
                   static_cast<std::uint8_t>(m.size() - 1));
  }
  const std::uint8_t length = writer.finish(next_seq_);
  if (length == 0) return {};
  std::vector<std::uint8_t> bytes(writer.data(), writer.data() + length);
  unacked_.push_back({next_seq_, bytes, now_s, false});
  next_seq_ = static_cast<std::uint8_t>((next_seq_ + 1) & kSeqMask);
  ++health_.blocks_sent;
  return bytes;
}

void HostLink::receive(const std::uint8_t* data, std::size_t length, double now_s,
                       std::vector<Message>* messages) {
  rx_.insert(rx_.end(), data, data + length);
  for (;;) {
    const auto n = static_cast<std::uint8_t>(std::min<std::size_t>(rx_.size(), 255));
    const ScanResult r = scanner_.scan(rx_.data(), n);
    if (r.kind == ScanKind::kNeedMore) return;
    if (r.bad) ++health_.bad_blocks;
    if (r.kind == ScanKind::kBlock) {
      std::uint8_t pos = 0;
      Message m;
      while (decode_message(rx_.data() + kBlockHeader, r.payload_len, &pos, &m) ==
             DecodeResult::kMessage) {
        if (messages) messages->push_back(m);
      }
      if (synchronised_) {
        acknowledge(r.seq, r.payload_len == 0, now_s);
      } else {
        learn(r.seq, r.payload_len == 0, now_s);
      }
    }
    rx_.erase(rx_.begin(), rx_.begin() + r.consumed);
  }
}

// Every firmware block carries the next seq it expects: everything before it is acknowledged.
// An empty block that acknowledges nothing new is a NAK.
void HostLink::acknowledge(std::uint8_t expected, bool empty, double now_s) {
  const auto pos = std::find_if(unacked_.begin(), unacked_.end(),
                                [&](const Unacked& u) { return u.seq == expected; });
  const bool advanced = pos != unacked_.begin();
  if (advanced) {
    const Unacked& newest = *std::prev(pos);
    if (!newest.resent) health_.last_rtt_s = now_s - newest.sent_s;
    unacked_.erase(unacked_.begin(), pos);
    health_.last_ack_s = now_s;
  }
  if (empty && !advanced && !unacked_.empty()) {
    ++health_.naks;
    if (now_s > nak_deaf_until_s_) nak_pending_ = true;
  }
}

// Not yet synchronised: a reply that acknowledges one of ours confirms the numbering (only
// blocks with replies are sent meanwhile, so an empty block acknowledges nothing); any other
// block says what the firmware expects: a stale reply of an earlier host, or the NAK of a block
// numbered for a fresh board.
void HostLink::learn(std::uint8_t expected, bool empty, double now_s) {
  const bool acknowledges_ours =
      !empty && std::any_of(unacked_.begin(), unacked_.end(),
                            [&](const Unacked& u) { return ((u.seq + 1) & kSeqMask) == expected; });
  if (acknowledges_ours) {
    synchronised_ = true;
    acknowledge(expected, empty, now_s);
    return;
  }
  const std::uint8_t in_step = unacked_.empty() ? next_seq_ : unacked_.front().seq;
  if (expected != in_step) {
    resync(expected);
    ++health_.resyncs;
  } else if (empty && !unacked_.empty()) {
    nak_pending_ = true;  // numbered right, but lost on the way: send it again
  }
}

void HostLink::resync(std::uint8_t expected_seq) {
  std::uint8_t seq = static_cast<std::uint8_t>(expected_seq & kSeqMask);
  for (Unacked& u : unacked_) {
    u.seq = seq;
    u.bytes[1] = static_cast<std::uint8_t>(kSeqDest | seq);
    const auto body = static_cast<std::uint8_t>(u.bytes.size() - kBlockTrailer);
    const std::uint16_t crc = crc16(u.bytes.data(), body);
    u.bytes[body] = static_cast<std::uint8_t>(crc >> 8);
    u.bytes[body + 1] = static_cast<std::uint8_t>(crc & 0xff);
    seq = static_cast<std::uint8_t>((seq + 1) & kSeqMask);
  }
  next_seq_ = seq;
  nak_pending_ = !unacked_.empty();
  nak_deaf_until_s_ = -1e9;
}

std::vector<std::uint8_t> HostLink::retransmit(double now_s) {
  nak_pending_ = false;
  std::vector<std::uint8_t> bytes = {kSync};  // ends whatever garbage the firmware is skipping
  for (auto& u : unacked_) {
    bytes.insert(bytes.end(), u.bytes.begin(), u.bytes.end());
    u.sent_s = now_s;
    u.resent = true;
    ++health_.retransmitted;
  }
  nak_deaf_until_s_ = now_s + static_cast<double>(bytes.size()) * options_.byte_time_s;
  return bytes;
}

std::vector<std::uint8_t> HostLink::poll(double now_s) {
  if (unacked_.empty()) {
    nak_pending_ = false;
    return {};
  }
  if (nak_pending_) return retransmit(now_s);
  if (now_s - unacked_.front().sent_s > options_.retransmit_s) return retransmit(now_s);
  return {};
}

}  // namespace braccio::fw
