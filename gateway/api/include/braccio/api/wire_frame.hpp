#pragma once
// Wire frames: protobuf's length-delimited format on a byte stream. A wire frame is a base-128
// varint byte count (at most 5 bytes: lengths are 32-bit) followed by that many bytes of one
// message. ("Frame" alone, elsewhere in the gateway, is the 20 ms servo frame.)
//
// WireFrameDecoder is the receiving side as a push parser: feed it bytes as they arrive and it
// yields whole bodies. The length is checked against the maximum as soon as the prefix is
// complete, before any of the body is buffered; after an oversized or invalid prefix the
// decoder stays failed (the stream cannot be resynchronised) and yields nothing more.

#include <google/protobuf/message_lite.h>

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

namespace braccio::gateway {

/// The encoded frame (prefix and body) of a message.
std::string encode_wire_frame(const google::protobuf::MessageLite& message);
/// Appends the frame of `message` to `out`.
void append_wire_frame(const google::protobuf::MessageLite& message, std::string& out);
/// The varint prefix for a body of `size` bytes.
std::string encode_length(std::uint32_t size);

class WireFrameDecoder {
 public:
  enum class Status {
    kNeedMore,   // no whole frame yet
    kFrame,      // body() holds one frame's body
    kTooLarge,   // the prefix announces more than max_frame_bytes (failed for good)
    kBadPrefix,  // the prefix is not a varint of at most 5 bytes (failed for good)
  };

  explicit WireFrameDecoder(std::size_t max_frame_bytes) : max_(max_frame_bytes) {}

  /// Consumes bytes from `data` (advancing it) until one frame is complete or the bytes run
  /// out. After kFrame, body() is valid until the next call.
  Status next(std::string_view& data);
  const std::string& body() const { return body_; }
  /// The announced length of the last prefix (for kTooLarge messages).
  std::uint64_t announced_length() const { return length_; }
  bool failed() const { return failed_; }
  /// True between a frame's first byte and its last (a frame is half-received).
  bool mid_frame() const { return in_body_ || prefix_bytes_ > 0; }
  std::size_t max_frame_bytes() const { return max_; }
  /// The bytes the decoder's buffer holds (its capacity), for the gateway's memory budget.
  std::size_t held_bytes() const { return body_.capacity(); }
  /// Frees a buffer grown past 64 KiB for a large frame, once no frame is half read (body()
  /// is then empty): an idle connection keeps no large buffer.
  void trim();

 private:
  static constexpr std::size_t kReservedBytes = 64 << 10;
  std::size_t max_;
  bool in_body_ = false;
  bool failed_ = false;
  int prefix_bytes_ = 0;
  std::uint64_t length_ = 0;
  std::string body_;
};

}  // namespace braccio::gateway
