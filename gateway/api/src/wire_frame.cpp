#include "braccio/api/wire_frame.hpp"

#include <algorithm>

namespace braccio::gateway {

std::string encode_length(std::uint32_t size) {
  std::string out;
  do {
    auto byte = static_cast<std::uint8_t>(size & 0x7Fu);
    size >>= 7;
    if (size != 0) byte = static_cast<std::uint8_t>(byte | 0x80u);
    out.push_back(static_cast<char>(byte));
  } while (size != 0);
  return out;
}

void append_wire_frame(const google::protobuf::MessageLite& message, std::string& out) {
  const std::size_t size = message.ByteSizeLong();
  out += encode_length(static_cast<std::uint32_t>(size));
  const std::size_t at = out.size();
  out.resize(at + size);
  message.SerializeWithCachedSizesToArray(reinterpret_cast<std::uint8_t*>(out.data() + at));
}

std::string encode_wire_frame(const google::protobuf::MessageLite& message) {
  std::string out;
  append_wire_frame(message, out);
  return out;
}

void WireFrameDecoder::trim() {
  if (!mid_frame() && body_.capacity() > kReservedBytes) std::string().swap(body_);
}

WireFrameDecoder::Status WireFrameDecoder::next(std::string_view& data) {
  if (failed_) return Status::kTooLarge;
  while (!data.empty()) {
    if (!in_body_) {
      const auto byte = static_cast<std::uint8_t>(data.front());
      data.remove_prefix(1);
      length_ |= static_cast<std::uint64_t>(byte & 0x7Fu) << (7 * prefix_bytes_);
      ++prefix_bytes_;
      if (byte & 0x80u) {
        if (prefix_bytes_ == 5) {
          failed_ = true;
          return Status::kBadPrefix;
        }
        continue;
      }
      // The prefix is complete: check it before reading a byte of the body.
      if (length_ > max_ || length_ > 0xFFFFFFFFull) {
        failed_ = true;
        return Status::kTooLarge;
      }
      in_body_ = true;
      body_.clear();
      // The buffer grows with the bytes that come: a prefix alone, announcing max_frame_bytes,
      // holds 64 KiB at most.
      body_.reserve(std::min(static_cast<std::size_t>(length_), kReservedBytes));
    }
    const std::size_t want = static_cast<std::size_t>(length_) - body_.size();
    const std::size_t take = want < data.size() ? want : data.size();
    body_.append(data.data(), take);
    data.remove_prefix(take);
    if (body_.size() == length_) {
      in_body_ = false;
      prefix_bytes_ = 0;
      length_ = 0;
      return Status::kFrame;
    }
  }
  return Status::kNeedMore;
}

}  // namespace braccio::gateway
