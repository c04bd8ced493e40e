#pragma once
// The host's end of the link (host only, C++20): blocks out with seq numbers, the window of
// unacknowledged blocks, retransmission on a NAK or a timeout, acknowledgements and replies
// in, and the link's health (round trip, retransmissions, bad blocks). It owns no I/O and no
// clock: the caller writes what it returns and passes the time, so the same code runs against
// a serial port, a pseudo-terminal or simavr's simulated time. firmware/PROTOCOL.md is the
// specification.

#include <cstddef>
#include <cstdint>
#include <deque>
#include <span>
#include <vector>

#include "braccio_fw/commands.h"
#include "braccio_fw/link.h"

namespace braccio::fw {

/// A queue_setpoint message ({id, args...}, as HostLink::send takes it): the setpoint for
/// `frame`, M1..M6 given in servo degrees and sent in centidegrees, rounded.
std::vector<std::int32_t> queue_setpoint_message(std::uint32_t frame,
                                                 std::span<const double, 6> servo_deg);

class HostLink {
 public:
  struct Options {
    std::size_t max_unacked = 12;                    // blocks; a 4-bit seq tells 16 apart
    std::size_t window_bytes = kReceiveWindowBytes;  // unacknowledged bytes on the wire
    // Longer than the firmware needs for a full window (5 setpoint blocks at about 6 ms
    // each, and their bytes), so that a busy firmware is not taken for a lost block.
    double retransmit_s = 0.06;
    // The time one byte takes on the line (250000 baud; simavr counts 11 bits). The
    // firmware NAKs every block after a lost one; the NAKs that come while a retransmission
    // is still on the line are about the copies it replaces, so they are not answered.
    double byte_time_s = 11.0 / 250000.0;
    // False: the firmware has just booted and expects seq 0 (a Mega resets when its port is
    // opened). True: it may be anywhere in its sequence (a board without reset-on-open, a
    // second host on the same line), so the link learns it: until a block of its own is
    // acknowledged, every block from the firmware that acknowledges none of them tells the
    // seq the firmware expects, and resync() follows it. Send only blocks that get a reply
    // (identify, get_status) until synchronised(): an empty block is then always a NAK.
    bool learn_sequence = false;
  };
  struct Health {
    std::uint64_t blocks_sent = 0;
    std::uint64_t retransmitted = 0;  // blocks sent again
    std::uint64_t naks = 0;           // NAKs received
    std::uint64_t bad_blocks = 0;     // garbage or bad CRC from the firmware
    std::uint64_t resyncs = 0;        // times the seq was taken from the firmware (learning)
    double last_rtt_s = 0.0;          // send to acknowledgement, of a block sent once (Karn)
    double last_ack_s = 0.0;          // when the firmware last acknowledged anything
  };

  HostLink();
  explicit HostLink(const Options& options);

  /// Whether a block of `payload_bytes` fits the window now.
  bool can_send(std::size_t payload_bytes) const;
  /// Encodes messages ({id, args...} each) into one block with the next seq and records it as
  /// unacknowledged; returns its bytes to write. Empty if the messages exceed one block.
  std::vector<std::uint8_t> send(const std::vector<std::vector<std::int32_t>>& messages,
                                 double now_s);
  /// Takes bytes from the firmware; appends the messages they complete to `messages`.
  void receive(const std::uint8_t* data, std::size_t length, double now_s,
               std::vector<Message>* messages);
  /// Bytes to write now: the retransmission due after a NAK or a timeout (else empty).
  std::vector<std::uint8_t> poll(double now_s);
  /// The firmware expects `expected_seq` next: the unacknowledged blocks are renumbered from
  /// it (their seq and CRC rewritten; the firmware discarded them) and sent again on the
  /// next poll(), and new blocks follow them.
  void resync(std::uint8_t expected_seq);
  /// Whether the firmware has acknowledged a block of this link (always, unless learning).
  bool synchronised() const { return synchronised_; }
  /// The seq the next new block gets.
  std::uint8_t next_seq() const { return next_seq_; }

  std::size_t unacked() const { return unacked_.size(); }
  std::size_t unacked_bytes() const;
  const Health& health() const { return health_; }

 private:
  struct Unacked {
    std::uint8_t seq;
    std::vector<std::uint8_t> bytes;
    double sent_s;
    bool resent;
  };
  void acknowledge(std::uint8_t expected, bool empty, double now_s);
  void learn(std::uint8_t expected, bool empty, double now_s);
  std::vector<std::uint8_t> retransmit(double now_s);

  Options options_;
  BlockScanner scanner_;
  std::vector<std::uint8_t> rx_;
  std::deque<Unacked> unacked_;
  std::uint8_t next_seq_ = 0;
  bool nak_pending_ = false;
  bool synchronised_ = true;
  double nak_deaf_until_s_ = -1e9;  // the end of the last retransmission's time on the line
  Health health_;
};

}  // namespace braccio::fw
