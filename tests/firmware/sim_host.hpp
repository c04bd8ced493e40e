#pragma once
// The host's end of the link for the tests under simavr: blocks out with seq numbers, a
// window of unacknowledged ones, retransmission on a NAK or a timeout, replies decoded. Run on
// simulated time, so the tests wait on the firmware's clock, not the wall's.

#include <algorithm>
#include <cstdint>
#include <deque>
#include <vector>

#include "braccio_fw/commands.h"
#include "braccio_fw/link.h"
#include "mega_sim.hpp"

namespace braccio::fw::testing {

class SimHost {
 public:
  explicit SimHost(mega_sim::MegaSim& sim) : sim_(sim) {}

  /// Sends one block of messages (each {id, args...}) within the window, running the AVR
  /// while the window is full.
  void send(const std::vector<std::vector<int32_t>>& messages) {
    BlockWriter writer;
    writer.begin();
    for (const auto& m : messages) {
      encode_message(writer, static_cast<uint8_t>(m[0]), m.data() + 1,
                     static_cast<uint8_t>(m.size() - 1));
    }
    const uint8_t length = writer.finish(next_seq_);
    Unacked block{next_seq_, std::vector<uint8_t>(writer.data(), writer.data() + length), 0};
    next_seq_ = static_cast<uint8_t>((next_seq_ + 1) & kSeqMask);
    const double give_up = sim_.time_s() + 2.0;
    while (unacked_.size() >= kMaxUnacked || unacked_bytes() + length > kReceiveWindowBytes) {
      if (sim_.time_s() > give_up) {
        throw mega_sim::SimError("the firmware acknowledged nothing for 2 s");
      }
      step(0.001);
    }
    block.sent_cycle = sim_.cycle();
    sim_.send(block.bytes);
    ++blocks_sent_;
    unacked_.push_back(std::move(block));
  }

  /// Runs the AVR for `seconds`, reading replies and retransmitting as needed.
  void step(double seconds) {
    const uint64_t end = sim_.cycle() + static_cast<uint64_t>(seconds * mega_sim::kCpuHz);
    while (sim_.cycle() < end) {
      sim_.run_until(std::min(end, sim_.cycle() + 1600));  // 100 us slices
      receive();
      if (!unacked_.empty() &&
          mega_sim::cycles_to_s(sim_.cycle() - unacked_.front().sent_cycle) > kRetransmitS) {
        retransmit();
      }
    }
  }

  /// Runs until a message with `id` arrives (or `timeout_s` of simulated time passes).
  bool wait_for(uint8_t id, double timeout_s, Message* out = nullptr) {
    const double end = sim_.time_s() + timeout_s;
    while (sim_.time_s() < end) {
      for (size_t i = 0; i < inbox_.size(); ++i) {
        if (inbox_[i].id == id) {
          if (out) *out = inbox_[i];
          inbox_.erase(inbox_.begin() + static_cast<long>(i));
          return true;
        }
      }
      step(0.0005);
    }
    return false;
  }

  bool idle() const { return unacked_.empty(); }
  std::vector<Message>& inbox() { return inbox_; }
  int retransmissions() const { return retransmissions_; }
  int blocks_sent() const { return blocks_sent_; }
  double last_ack_s() const { return last_ack_s_; }

 private:
  struct Unacked {
    uint8_t seq;
    std::vector<uint8_t> bytes;
    uint64_t sent_cycle;
  };
  static constexpr size_t kMaxUnacked = 12;
  // Longer than the firmware needs to work through a full window (about 10 setpoints at up
  // to 6 ms each), so a slow firmware is not mistaken for a lost block.
  static constexpr double kRetransmitS = 0.1;
  static constexpr double kNakHoldoffS = 0.012;  // 192 bytes at 25000 bytes/s, and a little

  size_t unacked_bytes() const {
    size_t n = 0;
    for (const auto& u : unacked_) n += u.bytes.size();
    return n;
  }

  void retransmit() {
    last_retransmit_cycle_ = sim_.cycle();
    const uint8_t resync[] = {kSync};  // ends whatever garbage the firmware is skipping
    sim_.send(resync, 1);
    for (auto& u : unacked_) {
      u.sent_cycle = sim_.cycle();
      sim_.send(u.bytes);
      ++retransmissions_;
    }
  }

  // The firmware's seq field is the next seq it expects: everything before it is acknowledged.
  // An empty block that acknowledges nothing new is a NAK: resend from there, once per NAK'd
  // seq (the firmware NAKs every block that follows a lost one).
  void acknowledge(uint8_t expected, bool empty) {
    const auto pos = std::find_if(unacked_.begin(), unacked_.end(),
                                  [&](const Unacked& u) { return u.seq == expected; });
    const bool advanced = pos != unacked_.begin();
    if (pos == unacked_.end()) {
      unacked_.clear();
    } else {
      unacked_.erase(unacked_.begin(), pos);
    }
    last_ack_s_ = sim_.time_s();
    // The firmware NAKs every block after a lost one, so answer a NAK only if the last
    // resend is older than the time the window takes to arrive.
    if (empty && !advanced && !unacked_.empty() &&
        mega_sim::cycles_to_s(sim_.cycle() - last_retransmit_cycle_) > kNakHoldoffS) {
      retransmit();
    }
  }

  void receive() {
    const auto bytes = sim_.take_received();
    rx_.insert(rx_.end(), bytes.begin(), bytes.end());
    for (;;) {
      const auto n = static_cast<uint8_t>(std::min<size_t>(rx_.size(), 255));
      const ScanResult r = scanner_.scan(rx_.data(), n);
      if (r.kind == ScanKind::kNeedMore) return;
      if (r.kind == ScanKind::kBlock) {
        uint8_t pos = 0;
        Message m;
        while (decode_message(rx_.data() + kBlockHeader, r.payload_len, &pos, &m) ==
               DecodeResult::kMessage) {
          inbox_.push_back(m);
        }
        acknowledge(r.seq, r.payload_len == 0);
      }
      rx_.erase(rx_.begin(), rx_.begin() + r.consumed);
    }
  }

  mega_sim::MegaSim& sim_;
  BlockScanner scanner_;
  std::vector<uint8_t> rx_;
  std::deque<Unacked> unacked_;
  std::vector<Message> inbox_;
  uint8_t next_seq_ = 0;
  uint64_t last_retransmit_cycle_ = 0;
  int retransmissions_ = 0;
  int blocks_sent_ = 0;
  double last_ack_s_ = 0.0;
};

}  // namespace braccio::fw::testing
