#include "braccio_fw/link.h"

namespace braccio {
namespace fw {

uint16_t crc16_update(uint16_t crc, uint8_t byte) {
  // The byte-wise form of the reflected 0x8408 polynomial (avr-libc's _crc_ccitt_update).
  uint8_t x = static_cast<uint8_t>(byte ^ (crc & 0xff));
  x = static_cast<uint8_t>(x ^ (x << 4));
  return static_cast<uint16_t>(((static_cast<uint16_t>(x) << 8) | (crc >> 8)) ^ (x >> 4) ^
                               (static_cast<uint16_t>(x) << 3));
}

uint16_t crc16(const uint8_t* data, uint8_t length) {
  uint16_t crc = 0xffff;
  for (uint8_t i = 0; i < length; ++i) crc = crc16_update(crc, data[i]);
  return crc;
}

uint8_t vlq_encode(int32_t value, uint8_t* out) {
  // Klipper's encoding: 7 bits a byte, most significant first, continuation in bit 7; the
  // first byte's bits 6..5 = 11 marks a negative number, so -32..95 fits one byte.
  uint8_t n = 0;
  if (value < -(1L << 26) || value >= (3L << 26))
    out[n++] = static_cast<uint8_t>(((value >> 28) & 0x7f) | 0x80);
  if (value < -(1L << 19) || value >= (3L << 19))
    out[n++] = static_cast<uint8_t>(((value >> 21) & 0x7f) | 0x80);
  if (value < -(1L << 12) || value >= (3L << 12))
    out[n++] = static_cast<uint8_t>(((value >> 14) & 0x7f) | 0x80);
  if (value < -(1L << 5) || value >= (3L << 5))
    out[n++] = static_cast<uint8_t>(((value >> 7) & 0x7f) | 0x80);
  out[n++] = static_cast<uint8_t>(value & 0x7f);
  return n;
}

bool vlq_decode(const uint8_t* data, uint8_t length, uint8_t* pos, int32_t* value) {
  uint8_t p = *pos;
  if (p >= length) return false;
  uint8_t c = data[p++];
  uint32_t v = c & 0x7f;
  if ((c & 0x60) == 0x60) v |= ~static_cast<uint32_t>(0x1f);  // negative: sign-extend
  for (uint8_t count = 1; c & 0x80; ++count) {
    if (p >= length || count >= kVlqMaxBytes) return false;
    c = data[p++];
    v = (v << 7) | (c & 0x7f);
  }
  *pos = p;
  *value = static_cast<int32_t>(v);
  return true;
}

void BlockWriter::append(int32_t value) {
  uint8_t bytes[kVlqMaxBytes];
  const uint8_t n = vlq_encode(value, bytes);
  if (overflow_ || length_ + n > kBlockMax - kBlockTrailer) {
    overflow_ = true;
    return;
  }
  for (uint8_t i = 0; i < n; ++i) buffer_[length_++] = bytes[i];
}

uint8_t BlockWriter::finish(uint8_t seq) {
  if (overflow_) return 0;
  const uint8_t total = static_cast<uint8_t>(length_ + kBlockTrailer);
  buffer_[0] = total;
  buffer_[1] = static_cast<uint8_t>(kSeqDest | (seq & kSeqMask));
  const uint16_t crc = crc16(buffer_, length_);
  buffer_[length_] = static_cast<uint8_t>(crc >> 8);
  buffer_[length_ + 1] = static_cast<uint8_t>(crc & 0xff);
  buffer_[length_ + 2] = kSync;
  return total;
}

ScanResult BlockScanner::scan(const uint8_t* buffer, uint8_t length) {
  ScanResult r;
  if (length == 0) return r;
  if (resync_) {
    for (uint8_t i = 0; i < length; ++i) {
      if (buffer[i] == kSync) {
        resync_ = false;
        r.kind = ScanKind::kDiscarded;
        r.consumed = static_cast<uint8_t>(i + 1);
        return r;
      }
    }
    r.kind = ScanKind::kDiscarded;
    r.consumed = length;
    return r;
  }
  if (buffer[0] == kSync) {  // a sync byte between blocks (the host may send one to resync)
    r.kind = ScanKind::kDiscarded;
    r.consumed = 1;
    return r;
  }
  const uint8_t block_len = buffer[0];
  bool bad = block_len < kBlockMin || block_len > kBlockMax;
  if (!bad && length >= 2) bad = (buffer[1] & static_cast<uint8_t>(~kSeqMask)) != kSeqDest;
  if (!bad) {
    if (length < block_len) return r;  // kNeedMore
    const uint8_t body = static_cast<uint8_t>(block_len - kBlockTrailer);
    const uint16_t crc = static_cast<uint16_t>((buffer[body] << 8) | buffer[body + 1]);
    bad = buffer[block_len - 1] != kSync || crc16(buffer, body) != crc;
    if (!bad) {
      r.kind = ScanKind::kBlock;
      r.consumed = block_len;
      r.seq = buffer[1] & kSeqMask;
      r.payload_len = static_cast<uint8_t>(block_len - kBlockMin);
      return r;
    }
  }
  // A bad block: drop through the first sync byte after its start, so that a good block
  // hiding behind a corrupted length byte is found again (bytes after that sync are rescanned).
  r.kind = ScanKind::kDiscarded;
  r.bad = true;
  for (uint8_t i = 1; i < length; ++i) {
    if (buffer[i] == kSync) {
      r.consumed = static_cast<uint8_t>(i + 1);
      return r;
    }
  }
  resync_ = true;
  r.consumed = length;
  return r;
}

LinkReceiver::Step LinkReceiver::step(const uint8_t* buffer, uint8_t length) {
  Step s;
  const ScanResult r = scanner_.scan(buffer, length);
  s.consumed = r.consumed;
  if (r.kind == ScanKind::kDiscarded) {
    if (r.bad) {
      ++bad_blocks_;
      if (!nak_sent_in_episode_) {
        nak_sent_in_episode_ = true;
        ++naks_sent_;
        s.action = Action::kNak;
      }
    }
    return s;
  }
  if (r.kind != ScanKind::kBlock) return s;
  s.well_formed = true;
  nak_sent_in_episode_ = false;
  if (r.seq != expected_) {  // lost block: discard until the host retransmits it
    ++out_of_sequence_;
    ++naks_sent_;
    s.action = Action::kNak;
    return s;
  }
  expected_ = static_cast<uint8_t>((expected_ + 1) & kSeqMask);
  s.action = Action::kDispatch;
  s.payload_len = r.payload_len;
  return s;
}

}  // namespace fw
}  // namespace braccio
