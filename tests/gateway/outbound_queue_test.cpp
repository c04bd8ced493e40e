#include "braccio/server/outbound_queue.hpp"

#include <gtest/gtest.h>

#include <memory>
#include <string>

namespace braccio::gateway {
namespace {

WireFrame frame_of(std::size_t bytes, char fill = 'x') {
  return std::make_shared<const std::string>(bytes, fill);
}

TEST(OutboundQueue, PastTheMessageBoundAPushIsRefused) {
  OutboundQueue q({3, 1000});
  for (int i = 0; i < 3; ++i) EXPECT_TRUE(q.push(frame_of(10)));
  EXPECT_FALSE(q.push(frame_of(10)));
  EXPECT_EQ(q.event_count(), 3u) << "the refused frame is not kept";
  EXPECT_EQ(q.event_bytes(), 30u);
}

TEST(OutboundQueue, PastTheByteBoundAPushIsRefused) {
  OutboundQueue q({100, 25});
  EXPECT_TRUE(q.push(frame_of(10)));
  EXPECT_TRUE(q.push(frame_of(15)));  // exactly at the bound
  EXPECT_FALSE(q.push(frame_of(1)));
  q.clear_events();
  EXPECT_TRUE(q.empty());
  EXPECT_TRUE(q.push(frame_of(25)));
}

TEST(OutboundQueue, TheSlowConsumerErrorNamesBothBounds) {
  const v1::Error e = OutboundQueue({7, 4096}).slow_consumer_error();
  EXPECT_EQ(e.code(), v1::SLOW_CONSUMER);
  EXPECT_NE(e.message().find("7 messages"), std::string::npos) << e.message();
  EXPECT_NE(e.message().find("4096 bytes"), std::string::npos) << e.message();
}

TEST(OutboundQueue, OnlyTheNewestTelemetryIsKeptAndEventsGoFirst) {
  OutboundQueue q({10, 1000});
  q.set_telemetry(frame_of(1, 'a'));
  q.set_telemetry(frame_of(1, 'b'));
  EXPECT_TRUE(q.push(frame_of(1, 'e')));
  EXPECT_EQ(*q.pop(), "e");
  EXPECT_EQ(*q.pop(), "b");
  EXPECT_TRUE(q.empty());
  EXPECT_EQ(q.event_bytes(), 0u);
}

TEST(OutboundQueue, TheLastMessageGoesPastTheBoundsAndDropsTheTelemetry) {
  OutboundQueue q({1, 10});
  EXPECT_TRUE(q.push(frame_of(10, 'e')));
  q.set_telemetry(frame_of(1, 't'));
  q.push_last(frame_of(20, 'g'));
  EXPECT_FALSE(q.has_telemetry());
  EXPECT_EQ(*q.pop(), std::string(10, 'e'));
  EXPECT_EQ(*q.pop(), std::string(20, 'g'));
  EXPECT_TRUE(q.empty());
}

}  // namespace
}  // namespace braccio::gateway
