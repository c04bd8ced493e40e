// HostLink against the firmware's own Controller on the host: the window, acknowledgement,
// NAK and timeout retransmission, and a lossy line both ways that still delivers everything.

#include "braccio_fw/host_link.h"

#include <gtest/gtest.h>

#include <random>
#include <vector>

#include "braccio_fw/controller.h"

namespace braccio::fw {
namespace {

struct Line {  // what the firmware sent, byte by byte
  std::vector<uint8_t> bytes;
};
bool to_line(void* context, const uint8_t* block, uint8_t length) {
  auto* line = static_cast<Line*>(context);
  line->bytes.insert(line->bytes.end(), block, block + length);
  return true;
}

// Feeds bytes to the controller as its receive loop does.
void feed(Controller& fw, std::vector<uint8_t>& rx, const std::vector<uint8_t>& bytes) {
  rx.insert(rx.end(), bytes.begin(), bytes.end());
  for (;;) {
    const auto n = static_cast<uint8_t>(std::min<size_t>(rx.size(), kBlockMax));
    const uint8_t consumed = fw.receive(rx.data(), n);
    if (consumed == 0) return;
    rx.erase(rx.begin(), rx.begin() + consumed);
  }
}

TEST(HostLink, WindowHoldsTwelveBlocksOrItsBytes) {
  HostLink link;
  for (int i = 0; i < 12; ++i) {
    ASSERT_TRUE(link.can_send(1)) << i;
    ASSERT_FALSE(link.send({{kMsg_get_status}}, 0.0).empty());
  }
  EXPECT_FALSE(link.can_send(1)) << "twelve blocks unacknowledged";
  HostLink bytes;
  while (bytes.can_send(24)) {
    bytes.send({{kMsg_queue_setpoint, 100000, 18000, 18000, 18000, 18000, 18000, 7300}}, 0.0);
  }
  EXPECT_LE(bytes.unacked_bytes(), kReceiveWindowBytes);
  EXPECT_GT(bytes.unacked_bytes() + 29, kReceiveWindowBytes);
}

TEST(HostLink, AcksFreeTheWindowAndMeasureTheRoundTrip) {
  Line line;
  Controller fw(to_line, &line);
  std::vector<uint8_t> rx;
  HostLink link;
  feed(fw, rx, link.send({{kMsg_identify}}, 1.0));
  feed(fw, rx, link.send({{kMsg_flush_queue}}, 1.0));
  EXPECT_EQ(link.unacked(), 2u);
  std::vector<Message> messages;
  link.receive(line.bytes.data(), line.bytes.size(), 1.004, &messages);
  EXPECT_EQ(link.unacked(), 0u);
  ASSERT_EQ(messages.size(), 1u);
  EXPECT_EQ(messages[0].id, kMsg_identify_reply);
  EXPECT_NEAR(link.health().last_rtt_s, 0.004, 1e-9);
  EXPECT_TRUE(link.poll(2.0).empty()) << "nothing to resend";
}

TEST(HostLink, ANakResendsFromTheLostBlockAndATimeoutToo) {
  Line line;
  Controller fw(to_line, &line);
  std::vector<uint8_t> rx;
  HostLink link;
  link.send({{kMsg_flush_queue}}, 0.0);  // lost on the way
  feed(fw, rx, link.send({{kMsg_flush_queue}}, 0.0));
  std::vector<Message> messages;
  link.receive(line.bytes.data(), line.bytes.size(), 0.001, &messages);
  line.bytes.clear();
  EXPECT_EQ(link.health().naks, 1u);
  const auto resend = link.poll(0.02);
  ASSERT_FALSE(resend.empty());
  EXPECT_EQ(resend.front(), kSync);
  feed(fw, rx, resend);
  link.receive(line.bytes.data(), line.bytes.size(), 0.021, &messages);
  line.bytes.clear();
  EXPECT_EQ(link.unacked(), 0u) << "both blocks arrived in order the second time";
  EXPECT_EQ(link.health().retransmitted, 2u);

  link.send({{kMsg_flush_queue}}, 1.0);  // lost, and nothing comes back
  EXPECT_TRUE(link.poll(1.05).empty());
  EXPECT_FALSE(link.poll(1.07).empty()) << "the retransmission timeout";
}

TEST(HostLink, EverythingArrivesInOrderOverALossyLineBothWays) {
  Line line;
  Controller fw(to_line, &line);
  std::vector<uint8_t> rx;
  HostLink link;
  std::mt19937 rng(5);
  const auto damage = [&](std::vector<uint8_t> bytes) {
    std::vector<uint8_t> out;
    for (uint8_t b : bytes) {
      const auto roll = rng() % 100;
      if (roll < 3) continue;  // dropped
      out.push_back(roll < 6 ? static_cast<uint8_t>(b ^ (1 + rng() % 255)) : b);
    }
    return out;
  };
  std::vector<Message> messages;
  int asked = 0;
  double now = 0.0;
  while (now < 60.0 && (asked < 300 || link.unacked() > 0)) {
    now += 0.001;
    if (asked < 300 && link.can_send(2)) {
      feed(fw, rx, damage(link.send({{kMsg_get_status}}, now)));
      ++asked;
    }
    std::vector<uint8_t> from_fw;
    from_fw.swap(line.bytes);
    link.receive(from_fw.data(), from_fw.size(), now, &messages);
    const auto resend = link.poll(now);
    if (!resend.empty()) feed(fw, rx, damage(resend));
  }
  EXPECT_EQ(link.unacked(), 0u) << "every block acknowledged in the end";
  EXPECT_GT(link.health().retransmitted, 10u);
  // Each get_status the firmware dispatched was answered once; replies may be lost, never
  // duplicated, and a block is dispatched once however often it is resent.
  EXPECT_LE(messages.size(), 300u);
  EXPECT_GT(messages.size(), 150u);
}

// A firmware an earlier host left mid-sequence (not reset: it expects seq 7 here). A host that
// assumed a fresh board would take the NAK of its identify (seq 0) for an acknowledgement and
// never hear the reply; one that learns the sequence renumbers its identify from the NAK,
// resends it, and is answered; its blocks from then on are taken in order.
HostLink::Options learning() {
  HostLink::Options o;
  o.learn_sequence = true;
  return o;
}

void leave_mid_sequence(Controller& fw, std::vector<uint8_t>& rx, Line& line, int blocks) {
  HostLink earlier;
  for (int i = 0; i < blocks; ++i) feed(fw, rx, earlier.send({{kMsg_flush_queue}}, 0.0));
  line.bytes.clear();  // what it answered went to the earlier host
}

TEST(HostLink, LearnsTheSequenceOfAFirmwareLeftMidSequence) {
  Line line;
  Controller fw(to_line, &line);
  std::vector<uint8_t> rx;
  leave_mid_sequence(fw, rx, line, 7);
  HostLink link(learning());
  EXPECT_FALSE(link.synchronised());
  feed(fw, rx, link.send({{kMsg_identify}}, 1.0));
  std::vector<Message> messages;
  link.receive(line.bytes.data(), line.bytes.size(), 1.001, &messages);
  line.bytes.clear();
  EXPECT_TRUE(messages.empty());
  EXPECT_EQ(link.health().resyncs, 1u);
  EXPECT_EQ(link.unacked(), 1u) << "the identify is still to be delivered";
  const auto resend = link.poll(1.002);  // at once, renumbered from the NAK's seq
  ASSERT_FALSE(resend.empty());
  feed(fw, rx, resend);
  link.receive(line.bytes.data(), line.bytes.size(), 1.003, &messages);
  line.bytes.clear();
  ASSERT_EQ(messages.size(), 1u);
  EXPECT_EQ(messages[0].id, kMsg_identify_reply);
  EXPECT_TRUE(link.synchronised());
  EXPECT_EQ(link.unacked(), 0u);
  EXPECT_EQ(link.next_seq(), 8u);
  // From now on in step: a status asked is answered, nothing resent.
  feed(fw, rx, link.send({{kMsg_get_status}}, 1.01));
  messages.clear();
  link.receive(line.bytes.data(), line.bytes.size(), 1.011, &messages);
  ASSERT_EQ(messages.size(), 1u);
  EXPECT_EQ(messages[0].id, kMsg_status);
  EXPECT_EQ(link.unacked(), 0u);
  EXPECT_EQ(link.health().resyncs, 1u);
}

TEST(HostLink, LearnsFromAStaleReplyBeforeItSendsAndFromTheBannerOfAFreshBoard) {
  // Bytes an earlier host left unread carry the seq the firmware expected: nothing is resent.
  Line line;
  Controller fw(to_line, &line);
  std::vector<uint8_t> rx;
  HostLink earlier;
  for (int i = 0; i < 5; ++i) feed(fw, rx, earlier.send({{kMsg_get_status}}, 0.0));
  HostLink link(learning());
  std::vector<Message> messages;
  link.receive(line.bytes.data(), line.bytes.size(), 1.0, &messages);
  line.bytes.clear();
  EXPECT_EQ(link.next_seq(), 5u);
  EXPECT_FALSE(link.synchronised()) << "none of its own blocks acknowledged yet";
  feed(fw, rx, link.send({{kMsg_identify}}, 1.0));
  messages.clear();
  link.receive(line.bytes.data(), line.bytes.size(), 1.001, &messages);
  ASSERT_EQ(messages.size(), 1u);
  EXPECT_EQ(messages[0].id, kMsg_identify_reply);
  EXPECT_TRUE(link.synchronised());

  Line boot_line;
  Controller booted(to_line, &boot_line);
  booted.send_banner();
  HostLink after_boot(learning());
  after_boot.receive(boot_line.bytes.data(), boot_line.bytes.size(), 0.0, &messages);
  EXPECT_EQ(after_boot.next_seq(), 0u) << "a fresh board expects seq 0";
}

}  // namespace
}  // namespace braccio::fw
