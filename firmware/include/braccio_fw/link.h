#pragma once
// The serial link's framing, shared by the firmware and the host (the gateway's MegaBackend
// links the same code as braccio::firmware_link): Klipper's block, CRC-16/MCRF4XX and VLQ
// integers. firmware/PROTOCOL.md is the specification; this is its one implementation.
//
//   block = <len> <seq> <payload: 0..59 bytes> <crc hi> <crc lo> <0x7e>
//
// len counts the whole block (5..64). seq is 0x10 | a 4-bit counter. The CRC covers len, seq
// and the payload. Portable C++ (gnu++14 on the AVR, C++20 on the host): no standard library,
// no allocation, no exceptions.

#include <stdint.h>

namespace braccio {
namespace fw {

constexpr uint8_t kBlockMin = 5;   // len, seq, crc (2), sync
constexpr uint8_t kBlockMax = 64;  // Klipper's limit: a block fits the MCU's receive buffer twice
constexpr uint8_t kBlockHeader = 2;
constexpr uint8_t kBlockTrailer = 3;
constexpr uint8_t kPayloadMax = kBlockMax - kBlockMin;
constexpr uint8_t kSync = 0x7e;
constexpr uint8_t kSeqDest = 0x10;  // the high nibble every seq byte carries
constexpr uint8_t kSeqMask = 0x0f;
// The host may have at most this many bytes unacknowledged on the wire. The firmware's
// receive buffer (255 bytes) holds them twice over: a retransmission may arrive while the
// first copies still wait behind a setpoint check (about 6 ms each on the AVR).
constexpr uint8_t kReceiveWindowBytes = 120;

/// CRC-16/MCRF4XX (init 0xFFFF, reflected polynomial 0x8408, no final xor), as Klipper and
/// avr-libc's _crc_ccitt_update: "123456789" gives 0x6F91.
uint16_t crc16_update(uint16_t crc, uint8_t byte);
uint16_t crc16(const uint8_t* data, uint8_t length);

/// Klipper's variable-length integer: 1 byte for -32..95, 2 bytes for -4096..12287, at most 5.
/// Unsigned values travel as their 32-bit two's-complement pattern.
constexpr uint8_t kVlqMaxBytes = 5;
/// Writes `value` at out[0..], returns the bytes written (1..5).
uint8_t vlq_encode(int32_t value, uint8_t* out);
/// Reads one integer from data[*pos..length); advances *pos. False (nothing read) if the
/// integer is cut off by `length` or longer than 5 bytes.
bool vlq_decode(const uint8_t* data, uint8_t length, uint8_t* pos, int32_t* value);

/// Builds blocks. begin(), then append values, then finish(seq) gives the block.
class BlockWriter {
 public:
  void begin() {
    length_ = kBlockHeader;
    overflow_ = false;
  }
  /// Appends one VLQ integer; sets overflow() instead if it does not fit.
  void append(int32_t value);
  /// Seals the block with seq's low nibble; returns its length, or 0 if an append overflowed.
  uint8_t finish(uint8_t seq);
  const uint8_t* data() const { return buffer_; }
  uint8_t payload_length() const { return static_cast<uint8_t>(length_ - kBlockHeader); }
  bool overflow() const { return overflow_; }

 private:
  uint8_t buffer_[kBlockMax] = {};
  uint8_t length_ = kBlockHeader;
  bool overflow_ = false;
};

/// What scan_block() found at the start of a receive buffer.
enum class ScanKind : uint8_t {
  kNeedMore,   // not enough bytes yet: consume nothing, call again when more arrive
  kDiscarded,  // garbage, a leading sync byte or a bad block: drop `consumed` bytes
  kBlock,      // a well-formed block of `consumed` bytes
};

struct ScanResult {
  ScanKind kind = ScanKind::kNeedMore;
  uint8_t consumed = 0;
  uint8_t seq = 0;          // kBlock: the low nibble of its seq byte
  uint8_t payload_len = 0;  // kBlock: the payload starts at buffer + kBlockHeader
  bool bad = false;         // kDiscarded because a block was malformed or failed its CRC
};

/// Finds the block at the start of buffer[0..length), as Klipper's command_find_block: leading
/// sync bytes are skipped; after a bad length, seq byte, trailer or CRC, everything up to and
/// including the next sync byte is dropped (`resync` remembers that across calls). Never reads
/// past `length`.
class BlockScanner {
 public:
  ScanResult scan(const uint8_t* buffer, uint8_t length);
  bool resyncing() const { return resync_; }

 private:
  bool resync_ = false;
};

/// The receiving end's sequence bookkeeping (the firmware's, for blocks from the host): a
/// block in sequence is to be dispatched and acknowledged; one out of sequence, or a bad
/// block, is answered with one NAK per error episode. ACK and NAK are both an empty block
/// whose seq is the next sequence number expected; the host retransmits from there.
class LinkReceiver {
 public:
  enum class Action : uint8_t {
    kNone,      // nothing to do (need more bytes, or a repeated error)
    kDispatch,  // a block in sequence: run its payload, then send an ACK
    kNak,       // send a NAK now (the expected seq has not moved)
  };
  struct Step {
    Action action = Action::kNone;
    uint8_t consumed = 0;
    uint8_t payload_len = 0;   // kDispatch: payload at buffer + kBlockHeader
    bool well_formed = false;  // a good block, in sequence or not (the link is alive)
  };

  /// Looks at the receive buffer's start; the caller drops `consumed` bytes after acting.
  Step step(const uint8_t* buffer, uint8_t length);
  /// The seq (low nibble) the next ACK or NAK carries.
  uint8_t expected_seq() const { return expected_; }

  uint32_t bad_blocks() const { return bad_blocks_; }
  uint32_t out_of_sequence() const { return out_of_sequence_; }
  uint32_t naks_sent() const { return naks_sent_; }

 private:
  BlockScanner scanner_;
  uint8_t expected_ = 0;
  bool nak_sent_in_episode_ = false;
  uint32_t bad_blocks_ = 0;
  uint32_t out_of_sequence_ = 0;
  uint32_t naks_sent_ = 0;
};

}  // namespace fw
}  // namespace braccio
