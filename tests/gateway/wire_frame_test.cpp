#include "braccio/api/wire_frame.hpp"

#include <gtest/gtest.h>

#include "braccio/api.hpp"

namespace braccio::gateway {
namespace {

v1::ClientMessage ping(std::uint64_t id, std::size_t payload) {
  v1::ClientMessage m;
  m.set_request_id(id);
  m.mutable_ping()->set_payload(std::string(payload, 'x'));
  return m;
}

TEST(Framing, RoundTripsMessagesFedOneByteAtATime) {
  std::string stream;
  for (int i = 1; i <= 3; ++i)
    append_wire_frame(ping(static_cast<std::uint64_t>(i), static_cast<std::size_t>(i) * 100),
                      stream);
  WireFrameDecoder d(1024);
  int got = 0;
  for (char c : stream) {
    std::string_view one(&c, 1);
    if (d.next(one) == WireFrameDecoder::Status::kFrame) {
      v1::ClientMessage m;
      ASSERT_TRUE(m.ParseFromString(d.body()));
      ++got;
      EXPECT_EQ(m.request_id(), static_cast<std::uint64_t>(got));
      EXPECT_EQ(m.ping().payload().size(), static_cast<std::size_t>(got) * 100);
    }
  }
  EXPECT_EQ(got, 3);
}

TEST(Framing, TheLengthIsCheckedBeforeTheBody) {
  WireFrameDecoder d(100);
  std::string frame = encode_length(101);  // no body at all: the prefix alone must be refused
  std::string_view v(frame);
  EXPECT_EQ(d.next(v), WireFrameDecoder::Status::kTooLarge);
  EXPECT_EQ(d.announced_length(), 101u);
  EXPECT_TRUE(d.failed());
  std::string more = encode_wire_frame(ping(1, 1));
  std::string_view w(more);
  EXPECT_NE(d.next(w), WireFrameDecoder::Status::kFrame) << "a failed stream yields nothing more";
}

TEST(Framing, APrefixLongerThanFiveBytesIsRefused) {
  WireFrameDecoder d(1u << 30);
  std::string bad("\x80\x80\x80\x80\x80\x01", 6);
  std::string_view v(bad);
  EXPECT_EQ(d.next(v), WireFrameDecoder::Status::kBadPrefix);
}

TEST(Framing, AFrameAtTheLimitIsAccepted) {
  v1::ClientMessage m = ping(9, 50);
  const std::size_t size = m.ByteSizeLong();
  WireFrameDecoder d(size);
  std::string f = encode_wire_frame(m);
  std::string_view v(f);
  ASSERT_EQ(d.next(v), WireFrameDecoder::Status::kFrame);
  EXPECT_EQ(d.body().size(), size);
  EXPECT_TRUE(v.empty());
}

TEST(Framing, AnEmptyBodyIsAFrame) {
  WireFrameDecoder d(10);
  std::string f("\x00", 1);
  std::string_view v(f);
  EXPECT_EQ(d.next(v), WireFrameDecoder::Status::kFrame);
  EXPECT_TRUE(d.body().empty());
}

}  // namespace
}  // namespace braccio::gateway
