// SetpointStreamer against the firmware's own Controller over HostLink, as host_link_test.cpp
// tests HostLink: what it stamps, how far ahead it streams, the window, and what a status, a
// refusal and a hold make of the setpoints in the firmware. No clock, no I/O: "now" is a frame.

#include "braccio/backends/mega/setpoint_streamer.hpp"

#include <gtest/gtest.h>

#include <deque>
#include <vector>

#include "braccio_fw/arm.h"
#include "braccio_fw/controller.h"

namespace braccio::gateway {
namespace {

using A = fw::queue_setpoint_args;

// The firmware and the host's end of the link, wired back to back.
struct Rig {
  static bool to_host(void* context, const std::uint8_t* block, std::uint8_t length) {
    auto* rig = static_cast<Rig*>(context);
    rig->from_fw.insert(rig->from_fw.end(), block, block + length);
    return true;
  }
  // Sends a block to the firmware and hands its replies to the link; returns the messages.
  std::vector<fw::Message> send(const std::vector<std::vector<std::int32_t>>& block) {
    const std::vector<std::uint8_t> bytes = link.send(block, 0.0);
    EXPECT_FALSE(bytes.empty());
    rx.insert(rx.end(), bytes.begin(), bytes.end());
    for (;;) {
      const auto n = static_cast<std::uint8_t>(std::min<std::size_t>(rx.size(), fw::kBlockMax));
      const std::uint8_t consumed = firmware.receive(rx.data(), n);
      if (consumed == 0) break;
      rx.erase(rx.begin(), rx.begin() + consumed);
    }
    std::vector<fw::Message> messages;
    link.receive(from_fw.data(), from_fw.size(), 0.0, &messages);
    from_fw.clear();
    return messages;
  }
  // Streams every block the streamer gives until it gives none; returns the stamps.
  std::vector<std::uint32_t> stream(double now_frame) {
    std::vector<std::uint32_t> stamps;
    for (;;) {
      const auto block = streamer.next_block(pending, now_frame, link);
      if (block.empty()) return stamps;
      for (const auto& m : block) {
        EXPECT_EQ(m[0], fw::kMsg_queue_setpoint);
        stamps.push_back(static_cast<std::uint32_t>(m[1 + A::frame]));
      }
      for (const fw::Message& reply : send(block)) replies.push_back(reply);
    }
  }
  fw::Message status() {
    for (const fw::Message& m : send({{fw::kMsg_get_status}})) {
      if (m.id == fw::kMsg_status) return m;
    }
    ADD_FAILURE() << "no status";
    return {};
  }

  fw::Controller firmware{to_host, this};
  fw::HostLink link;
  std::vector<std::uint8_t> rx, from_fw;
  SetpointStreamer streamer;
  std::deque<Setpoint> pending;
  std::vector<fw::Message> replies;
};

// Setpoints at the firmware's home pose, seq first..first+n-1 (every one within its limits).
std::deque<Setpoint> at_home(std::uint64_t first, int n) {
  std::deque<Setpoint> setpoints;
  for (int i = 0; i < n; ++i) {
    Setpoint sp;
    sp.seq = first + static_cast<std::uint64_t>(i);
    for (int j = 0; j < 6; ++j) sp.servo_deg[j] = fw::kServoHomeCdeg[j] / 100.0;
    setpoints.push_back(sp);
  }
  return setpoints;
}

TEST(SetpointStreamer, ARunStartsItsLeadAheadAndFollowsOneAFrameInCentidegrees) {
  Rig rig;
  rig.pending = at_home(1, 5);
  rig.pending[0].servo_deg[1] = 90.004;  // rounded to the nearest centidegree
  const auto block = rig.streamer.next_block(rig.pending, 100.4, rig.link);
  ASSERT_EQ(block.size(), SetpointStreamer::kSetpointsPerBlock);
  // A clean link that has measured nothing: 2 frames and one retransmission, 5 frames.
  EXPECT_EQ(block[0][1 + A::frame], 105);
  EXPECT_EQ(block[1][1 + A::frame], 106);
  EXPECT_EQ(block[0][1 + A::m2_cdeg], 9000);
  EXPECT_EQ(rig.pending.size(), 3u);
  EXPECT_EQ(rig.streamer.in_firmware(), 2u);
  rig.send(block);
  EXPECT_EQ(rig.stream(100.6), (std::vector<std::uint32_t>{107, 108, 109}));
  EXPECT_TRUE(rig.pending.empty());
  EXPECT_EQ(rig.streamer.in_firmware(), 5u);
}

TEST(SetpointStreamer, ItStreamsAtMostTwentyFiveFramesAheadAndGoesOnAsTheFramesCome) {
  Rig rig;
  rig.pending = at_home(1, 40);
  const std::vector<std::uint32_t> stamps = rig.stream(0.0);
  ASSERT_FALSE(stamps.empty());
  EXPECT_EQ(stamps.front(), 5u);
  EXPECT_EQ(stamps.back(), 25u) << "kMaxLeadFrames ahead of frame 0";
  EXPECT_EQ(rig.pending.size(), 40u - stamps.size());
  for (int i = 0; i < 10; ++i) rig.firmware.on_frame();
  EXPECT_EQ(rig.stream(10.0).back(), 35u);
  for (const fw::Message& m : rig.replies) EXPECT_NE(m.id, fw::kMsg_setpoint_refused);
}

TEST(SetpointStreamer, TheLinksWindowBoundsWhatIsInFlight) {
  Rig rig;
  rig.pending = at_home(1, 20);
  std::size_t sent = 0;
  for (;;) {  // nothing acknowledged: the window fills
    const auto block = rig.streamer.next_block(rig.pending, 0.0, rig.link);
    if (block.empty()) break;
    ASSERT_FALSE(rig.link.send(block, 0.0).empty());
    sent += block.size();
  }
  EXPECT_GT(sent, 0u);
  EXPECT_LT(sent, 20u);
  EXPECT_FALSE(rig.link.can_send(24)) << "stopped by the window, not the lead";
  EXPECT_EQ(rig.pending.size(), 20u - sent) << "what did not fit waits in pending";
}

TEST(SetpointStreamer, AStatusSaysWhichWerePlayedAndWhichDroppedLate) {
  Rig rig;
  rig.pending = at_home(1, 4);
  EXPECT_EQ(rig.stream(0.0), (std::vector<std::uint32_t>{5, 6, 7, 8}));
  for (int i = 0; i < 6; ++i) rig.firmware.on_frame();
  const fw::Message status = rig.status();
  const auto frame = static_cast<std::uint32_t>(status.args[fw::status_args::frame]);
  const auto played_frame =
      static_cast<std::uint32_t>(status.args[fw::status_args::last_played_frame]);
  EXPECT_EQ(frame, 6u);
  EXPECT_EQ(played_frame, 6u);
  SetpointStreamer::Progress progress = rig.streamer.on_status(frame, played_frame);
  ASSERT_EQ(progress.played.size(), 2u);
  EXPECT_EQ(progress.played[0].seq, 1u);
  EXPECT_EQ(progress.played[1].seq, 2u);
  EXPECT_EQ(progress.dropped, "");
  EXPECT_EQ(rig.streamer.in_firmware(), 2u);
  // Frame 8 has come and the firmware last played 7: the one for 8 was dropped.
  progress = rig.streamer.on_status(8, 7);
  ASSERT_EQ(progress.played.size(), 1u);
  EXPECT_EQ(progress.played[0].seq, 3u);
  EXPECT_EQ(progress.dropped,
            "the firmware dropped setpoint 4 (frame 8): it was still queued when its frame passed");
  EXPECT_EQ(rig.streamer.in_firmware(), 0u);
}

TEST(SetpointStreamer, ARefusalNamesTheSeqStampedForItsFrameOnce) {
  Rig rig;
  rig.pending = at_home(7, 2);
  rig.pending[1].servo_deg[0] = 250.0;  // beyond M1's limit: the firmware refuses it
  EXPECT_EQ(rig.stream(0.0), (std::vector<std::uint32_t>{5, 6}));
  ASSERT_EQ(rig.replies.size(), 1u);
  const fw::Message& refused = rig.replies[0];
  ASSERT_EQ(refused.id, fw::kMsg_setpoint_refused);
  const auto frame = static_cast<std::uint32_t>(refused.args[fw::setpoint_refused_args::frame]);
  EXPECT_EQ(frame, 6u);
  EXPECT_EQ(rig.streamer.on_refused(frame), std::optional<std::uint64_t>(8));
  EXPECT_EQ(rig.streamer.on_refused(frame), std::nullopt) << "no longer in the firmware";
  EXPECT_EQ(rig.streamer.in_firmware(), 1u);
}

TEST(SetpointStreamer, AfterARestartOrARunGoneDryTheNextSetpointStartsANewRun) {
  Rig rig;
  rig.pending = at_home(1, 2);
  EXPECT_EQ(rig.stream(100.0), (std::vector<std::uint32_t>{105, 106}));
  rig.pending = at_home(3, 1);
  EXPECT_EQ(rig.streamer.next_block(rig.pending, 101.0, rig.link)[0][1 + A::frame], 107)
      << "4 frames ahead still: the run goes on";
  rig.pending = at_home(4, 1);
  EXPECT_EQ(rig.streamer.next_block(rig.pending, 105.5, rig.link)[0][1 + A::frame], 110)
      << "108 is within 3 frames of 105.5: a new run, 5 frames ahead";
  rig.streamer.restart();
  EXPECT_EQ(rig.streamer.in_firmware(), 0u) << "a hold emptied the firmware's queue";
  rig.pending = at_home(5, 1);
  EXPECT_EQ(rig.streamer.next_block(rig.pending, 106.0, rig.link)[0][1 + A::frame], 111);
}

TEST(SetpointStreamer, TheStartLeadGrowsWithTheRoundTripAndALossyLine) {
  fw::HostLink::Health h;
  EXPECT_EQ(SetpointStreamer::start_lead_frames(h), 5);
  h.last_rtt_s = 0.004;  // the emulator's pty
  EXPECT_EQ(SetpointStreamer::start_lead_frames(h), 6);
  h.last_rtt_s = 0.05;
  EXPECT_EQ(SetpointStreamer::start_lead_frames(h), 10);
  h = {};
  h.blocks_sent = 100;
  h.naks = 10;  // over 5 % of the blocks: three rounds of retransmission
  EXPECT_EQ(SetpointStreamer::start_lead_frames(h), 11);
  h.last_rtt_s = 1.0;
  EXPECT_EQ(SetpointStreamer::start_lead_frames(h), SetpointStreamer::kMaxStartLeadFrames);
}

}  // namespace
}  // namespace braccio::gateway
