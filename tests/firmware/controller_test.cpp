// The firmware's logic driven the way the AVR drives it: bytes in, frame ticks, blocks out.

#include "braccio_fw/controller.h"

#include <gtest/gtest.h>

#include <vector>

namespace braccio::fw {
namespace {

struct Wire {
  std::vector<std::vector<uint8_t>> blocks;  // what the firmware sent, block by block
  bool full = false;
};

bool collect(void* context, const uint8_t* block, uint8_t length) {
  auto* wire = static_cast<Wire*>(context);
  if (wire->full) return false;
  wire->blocks.emplace_back(block, block + length);
  return true;
}

struct Decoded {
  uint8_t seq = 0;
  std::vector<Message> messages;  // empty: an ACK or NAK
};

Decoded decode(const std::vector<uint8_t>& block) {
  BlockScanner scanner;
  const ScanResult r = scanner.scan(block.data(), static_cast<uint8_t>(block.size()));
  EXPECT_EQ(r.kind, ScanKind::kBlock);
  Decoded d;
  d.seq = r.seq;
  uint8_t pos = 0;
  Message m;
  while (decode_message(block.data() + kBlockHeader, r.payload_len, &pos, &m) ==
         DecodeResult::kMessage) {
    d.messages.push_back(m);
  }
  return d;
}

class ControllerTest : public ::testing::Test {
 protected:
  Wire wire;
  Controller fw{collect, &wire};
  uint8_t seq = 0;

  // Sends one block of messages and returns the messages the firmware answered with; checks
  // that it acknowledged the block.
  std::vector<Message> send(const std::vector<std::vector<int32_t>>& messages) {
    BlockWriter writer;
    writer.begin();
    for (const auto& m : messages) {
      encode_message(writer, static_cast<uint8_t>(m[0]), m.data() + 1,
                     static_cast<uint8_t>(m.size() - 1));
    }
    const uint8_t length = writer.finish(seq++);
    EXPECT_GT(length, 0);
    wire.blocks.clear();
    EXPECT_EQ(fw.receive(writer.data(), length), length);
    std::vector<Message> replies;
    EXPECT_FALSE(wire.blocks.empty());
    size_t empty_blocks = 0;
    for (const auto& block : wire.blocks) {
      const Decoded d = decode(block);
      EXPECT_EQ(d.seq, seq & kSeqMask) << "every reply acknowledges the block";
      empty_blocks += d.messages.empty();
      replies.insert(replies.end(), d.messages.begin(), d.messages.end());
    }
    EXPECT_EQ(empty_blocks, replies.empty() ? 1u : 0u)
        << "an empty ACK for a block with no reply, none for one that was answered";
    return replies;
  }

  static std::vector<int32_t> setpoint(uint32_t frame, std::vector<int32_t> cdeg) {
    std::vector<int32_t> m = {kMsg_queue_setpoint, static_cast<int32_t>(frame)};
    m.insert(m.end(), cdeg.begin(), cdeg.end());
    return m;
  }
  static std::vector<int32_t> home_plus(int channel, int32_t delta) {
    std::vector<int32_t> cdeg(kServoHomeCdeg, kServoHomeCdeg + kServoCount);
    cdeg[static_cast<size_t>(channel)] += delta;
    return cdeg;
  }
  void frames(int n) {
    for (int i = 0; i < n; ++i) fw.on_frame();
  }
};

TEST_F(ControllerTest, BannerAndIdentifyCarryVersionAndTableHash) {
  fw.send_banner();
  ASSERT_EQ(wire.blocks.size(), 1u);
  const Decoded banner = decode(wire.blocks[0]);
  ASSERT_EQ(banner.messages.size(), 1u);
  EXPECT_EQ(banner.messages[0].id, kMsg_banner);
  EXPECT_EQ(static_cast<uint32_t>(banner.messages[0].args[banner_args::command_hash]),
            kCommandTableHash);
  const auto replies = send({{kMsg_identify}});
  ASSERT_EQ(replies.size(), 1u);
  EXPECT_EQ(replies[0].id, kMsg_identify_reply);
  EXPECT_EQ(replies[0].args[identify_reply_args::version_major], kVersionMajor);
  EXPECT_EQ(static_cast<uint32_t>(replies[0].args[identify_reply_args::command_hash]),
            kCommandTableHash);
  EXPECT_EQ(replies[0].args[identify_reply_args::queue_capacity], kQueueCapacity);
  EXPECT_EQ(replies[0].args[identify_reply_args::frame_period_us], 20000);
  EXPECT_EQ(replies[0].args[identify_reply_args::receive_window_bytes], kReceiveWindowBytes);
}

TEST_F(ControllerTest, PlaysOneSetpointPerFrameAtItsStampAndHoldsWhenDry) {
  frames(3);  // frame 3
  EXPECT_TRUE(send({setpoint(5, home_plus(0, 500)), setpoint(6, home_plus(0, 1000)),
                    setpoint(8, home_plus(0, 1500))})
                  .empty());
  EXPECT_EQ(fw.queue_depth(), 3);
  frames(1);  // 4: nothing stamped, hold home
  EXPECT_EQ(fw.commanded()[0], kServoHomeCdeg[0]);
  frames(1);  // 5
  EXPECT_EQ(fw.commanded()[0], kServoHomeCdeg[0] + 500);
  frames(1);  // 6
  EXPECT_EQ(fw.commanded()[0], kServoHomeCdeg[0] + 1000);
  frames(1);  // 7: a gap holds the last
  EXPECT_EQ(fw.commanded()[0], kServoHomeCdeg[0] + 1000);
  frames(1);  // 8
  EXPECT_EQ(fw.commanded()[0], kServoHomeCdeg[0] + 1500);
  frames(10);  // dry: holds
  EXPECT_EQ(fw.commanded()[0], kServoHomeCdeg[0] + 1500);
  const auto status = send({{kMsg_get_status}});
  ASSERT_EQ(status.size(), 1u);
  EXPECT_EQ(status[0].args[status_args::frame], 18);             // frame
  EXPECT_EQ(status[0].args[status_args::queue_depth], 0);        // queue depth
  EXPECT_EQ(status[0].args[status_args::last_played_frame], 8);  // last played
  EXPECT_EQ(status[0].args[status_args::flags], kFlagLinkSeen);
  EXPECT_EQ(status[0].args[status_args::uptime_ms], 18 * 20);  // uptime ms
  EXPECT_EQ(status[0].args[status_args::m1_cdeg], kServoHomeCdeg[0] + 1500);
}

TEST_F(ControllerTest, RefusesAndReportsWhatBreaksALimitAndNeverPlaysIt) {
  const struct {
    std::vector<int32_t> message;
    uint8_t reason;
  } cases[] = {
      {setpoint(1, home_plus(1, 9000)), kRefusedJointLimit},   // M2 180 > 165
      {setpoint(1, home_plus(5, 40000)), kRefusedJointLimit},  // beyond int16 too
      {setpoint(1, home_plus(0, max_step_cdeg(0) + 1)), kRefusedSpeedLimit},
      {setpoint(100, {9000, 16500, 18000, 0, 9000, 7300}), kRefusedFloorGuard},
      {setpoint(0, home_plus(0, 0)), kRefusedLate},  // frame 0 is now
  };
  for (const auto& c : cases) {
    const auto replies = send({c.message});
    ASSERT_EQ(replies.size(), 1u);
    EXPECT_EQ(replies[0].id, kMsg_setpoint_refused);
    EXPECT_EQ(replies[0].args[setpoint_refused_args::reason], c.reason);
  }
  EXPECT_EQ(fw.queue_depth(), 0);
  frames(3);
  for (uint8_t i = 0; i < kServoCount; ++i) EXPECT_EQ(fw.commanded()[i], kServoHomeCdeg[i]);
  // Out of order after a queued one, and a full queue.
  EXPECT_TRUE(send({setpoint(10, home_plus(0, 0))}).empty());
  auto replies = send({setpoint(10, home_plus(0, 0))});
  ASSERT_EQ(replies.size(), 1u);
  EXPECT_EQ(replies[0].args[setpoint_refused_args::reason], kRefusedOutOfOrder);
  for (uint32_t f = 11; f < 10 + kQueueCapacity; ++f)
    EXPECT_TRUE(send({setpoint(f, home_plus(0, 0))}).empty());
  replies = send({setpoint(100, home_plus(0, 0))});
  ASSERT_EQ(replies.size(), 1u);
  EXPECT_EQ(replies[0].args[setpoint_refused_args::reason], kRefusedQueueFull);
  const auto counters = send({{kMsg_get_counters}});
  EXPECT_EQ(counters[0].args[counters_args::refused_setpoints], 7);  // refused setpoints
}

TEST_F(ControllerTest, SpeedIsCheckedAgainstTheLastQueuedPose) {
  const int32_t step = max_step_cdeg(0);
  EXPECT_TRUE(send({setpoint(1, home_plus(0, step)), setpoint(2, home_plus(0, 2 * step))}).empty());
  const auto replies = send({setpoint(3, home_plus(0, 3 * step + 2))});
  ASSERT_EQ(replies.size(), 1u);
  EXPECT_EQ(replies[0].args[setpoint_refused_args::reason], kRefusedSpeedLimit);
  EXPECT_EQ(replies[0].args[setpoint_refused_args::value], step + 2);
}

// set_calibration: the arm's servo offsets, which the floor guard judges with from then on,
// and their hash in its answer and in every status.
TEST_F(ControllerTest, ACalibrationIsTakenWithItsHashAndRefusedPastItsBoundOrWithAQueue) {
  const int16_t none[kServoCount] = {};
  auto status = send({{kMsg_get_status}});
  ASSERT_EQ(status.size(), 1u);
  EXPECT_EQ(static_cast<uint32_t>(status[0].args[status_args::calibration_hash]),
            offsets_hash(none))
      << "from boot, the URDF's arm";
  const int16_t offsets[kServoCount] = {150, -320, 40, 0, -5, 210};
  std::vector<int32_t> calibrate = {kMsg_set_calibration};
  calibrate.insert(calibrate.end(), offsets, offsets + kServoCount);
  auto replies = send({calibrate});
  ASSERT_EQ(replies.size(), 1u);
  EXPECT_EQ(replies[0].id, kMsg_calibration_set);
  const uint32_t hash = offsets_hash(offsets);
  EXPECT_NE(hash, offsets_hash(none));
  EXPECT_EQ(static_cast<uint32_t>(replies[0].args[calibration_set_args::calibration_hash]), hash);
  status = send({{kMsg_get_status}});
  EXPECT_EQ(static_cast<uint32_t>(status[0].args[status_args::calibration_hash]), hash);
  for (uint8_t i = 0; i < kServoCount; ++i) EXPECT_EQ(fw.servo_offsets_cdeg()[i], offsets[i]);

  // Past the URDF's bound: refused, the calibration before kept.
  std::vector<int32_t> too_far = {kMsg_set_calibration, 0, 0, 0, kMaxServoOffsetCdeg + 1, 0, 0};
  replies = send({too_far});
  ASSERT_EQ(replies.size(), 1u);
  EXPECT_EQ(replies[0].id, kMsg_command_error);
  EXPECT_EQ(replies[0].args[command_error_args::code], kErrorOutOfRange);
  EXPECT_EQ(replies[0].args[command_error_args::command_id], kMsg_set_calibration);
  // With a setpoint queued (judged by the calibration it was sent under): refused.
  EXPECT_TRUE(send({setpoint(5, home_plus(0, 0))}).empty());
  replies = send({{kMsg_set_calibration, 0, 0, 0, 0, 0, 0}});
  ASSERT_EQ(replies.size(), 1u);
  EXPECT_EQ(replies[0].args[command_error_args::code], kErrorQueueNotEmpty);
  status = send({{kMsg_get_status}});
  EXPECT_EQ(static_cast<uint32_t>(status[0].args[status_args::calibration_hash]), hash);
  // Emptied first, in the same block (as the gateway sends it): taken.
  replies = send({{kMsg_flush_queue}, {kMsg_set_calibration, 0, 0, 0, 0, 0, 0}});
  ASSERT_EQ(replies.size(), 1u);
  EXPECT_EQ(static_cast<uint32_t>(replies[0].args[calibration_set_args::calibration_hash]),
            offsets_hash(none));
}

// The floor guard applies to the calibrated arm: with the shoulder's servo 3 degrees further
// forward than the URDF's (offset -3), a pose that clears the table on the URDF's arm is
// refused, and with it 3 degrees back (+3) one that would not clear it is played.
TEST_F(ControllerTest, TheFloorGuardJudgesTheCalibratedArm) {
  const int16_t none[kServoCount] = {};
  // The forearm reaching down to the table: the shoulder's servo from straight forward back.
  int16_t clears[kServoCount] = {9000, 16500, 18000, 0, 9000, 7300};
  int16_t below[kServoCount] = {9000, 16500, 18000, 0, 9000, 7300};
  const float allowed_z = BRACCIO_FLOOR_TABLE_Z_M + BRACCIO_FLOOR_MARGIN_M;
  for (int16_t m2 = 16500; m2 > kServoLowCdeg[1]; m2 = static_cast<int16_t>(m2 - 10)) {
    clears[1] = m2;
    const float z = floor_clearance(clears, none).lowest_z_m;
    if (z >= allowed_z + 0.002f) break;  // the first 2 mm clear of the guard
    if (z < allowed_z) below[1] = m2;    // the last under it
  }
  ASSERT_GE(floor_clearance(clears, none).lowest_z_m, allowed_z);
  ASSERT_LT(floor_clearance(below, none).lowest_z_m, allowed_z);
  const auto calibrate = [&](int32_t m2_offset_cdeg) {
    const auto replies = send({{kMsg_set_calibration, 0, m2_offset_cdeg, 0, 0, 0, 0}});
    ASSERT_EQ(replies.size(), 1u);
    EXPECT_EQ(replies[0].id, kMsg_calibration_set);
  };
  const auto refused_reason = [&](const int16_t* pose) -> int32_t {
    const auto replies = send({setpoint(fw.frame() + 500, std::vector<int32_t>(pose, pose + 6))});
    send({{kMsg_flush_queue}});
    return replies.empty() ? 0 : replies[0].args[setpoint_refused_args::reason];
  };
  EXPECT_EQ(refused_reason(clears), 0);
  EXPECT_EQ(refused_reason(below), kRefusedFloorGuard);
  calibrate(-300);
  EXPECT_EQ(refused_reason(clears), kRefusedFloorGuard) << "this arm's shoulder is further down";
  calibrate(+300);
  EXPECT_EQ(refused_reason(below), 0) << "this arm's shoulder is further up";
}

TEST_F(ControllerTest, WatchdogHoldsWithin500msOfSilenceUntilReset) {
  EXPECT_TRUE(send({setpoint(2, home_plus(0, 100))}).empty());
  for (uint32_t f = 30; f < 40; ++f) EXPECT_TRUE(send({setpoint(f, home_plus(0, 200))}).empty());
  wire.blocks.clear();
  frames(24);  // 480 ms after the last block: still running
  EXPECT_EQ(fw.flags() & kFlagWatchdog, 0);
  EXPECT_EQ(fw.commanded()[0], kServoHomeCdeg[0] + 100);
  frames(1);  // 500 ms
  EXPECT_NE(fw.flags() & kFlagWatchdog, 0);
  ASSERT_EQ(wire.blocks.size(), 1u);
  const Decoded event = decode(wire.blocks[0]);
  EXPECT_EQ(event.messages[0].id, kMsg_hold_event);
  EXPECT_EQ(event.messages[0].args[hold_event_args::reason], kHoldWatchdog);
  EXPECT_EQ(fw.queue_depth(), 0) << "the queued motion is dropped";
  frames(20);
  EXPECT_EQ(fw.commanded()[0], kServoHomeCdeg[0] + 100) << "held, never limp or moving";
  auto replies = send({setpoint(60, home_plus(0, 100))});
  ASSERT_EQ(replies.size(), 1u);
  EXPECT_EQ(replies[0].args[setpoint_refused_args::reason], kRefusedHeld);
  EXPECT_TRUE(send({{kMsg_reset_hold}, setpoint(60, home_plus(0, 150))}).empty());
  EXPECT_EQ(fw.flags() & kFlagWatchdog, 0);
}

TEST_F(ControllerTest, ARepeatedBlockFeedsTheWatchdog) {
  EXPECT_TRUE(send({{kMsg_flush_queue}}).empty());
  for (int f = 0; f < 60; ++f) {  // 1.2 s of a host resending its last block
    frames(1);
    BlockWriter repeat;
    repeat.begin();
    encode_message(repeat, kMsg_flush_queue, nullptr, 0);
    const uint8_t length = repeat.finish(static_cast<uint8_t>(seq - 1));
    fw.receive(repeat.data(), length);
  }
  EXPECT_EQ(fw.flags() & kFlagWatchdog, 0) << "a good block out of sequence is a live link";
  frames(25);
  EXPECT_NE(fw.flags() & kFlagWatchdog, 0);
}

TEST_F(ControllerTest, EstopHoldsAndFlagsUntilReset) {
  EXPECT_TRUE(send({setpoint(1, home_plus(0, 100)), setpoint(2, home_plus(0, 200))}).empty());
  frames(1);
  const auto replies = send({{kMsg_emergency_stop}});
  ASSERT_EQ(replies.size(), 1u);
  EXPECT_EQ(replies[0].id, kMsg_hold_event);
  EXPECT_EQ(replies[0].args[hold_event_args::reason], kHoldEstop);
  frames(5);
  EXPECT_EQ(fw.commanded()[0], kServoHomeCdeg[0] + 100);
  EXPECT_NE(fw.flags() & kFlagEstop, 0);
  EXPECT_EQ(send({setpoint(20, home_plus(0, 100))})[0].args[setpoint_refused_args::reason],
            kRefusedHeld);
  EXPECT_TRUE(send({{kMsg_reset_hold}}).empty());
  EXPECT_EQ(fw.flags() & kFlagEstop, 0);
  EXPECT_TRUE(send({setpoint(20, home_plus(0, 100))}).empty());
}

TEST_F(ControllerTest, BadBlocksAreNakedAndUnknownCommandsReported) {
  const uint8_t garbage[] = {0x30, 0x31, kSync};
  wire.blocks.clear();
  EXPECT_EQ(fw.receive(garbage, sizeof garbage), sizeof garbage);
  ASSERT_EQ(wire.blocks.size(), 1u);
  const Decoded nak = decode(wire.blocks[0]);
  EXPECT_TRUE(nak.messages.empty());
  EXPECT_EQ(nak.seq, 0);
  for (const std::vector<int32_t>& wrong :
       {std::vector<int32_t>{kMsg_hold_event, 1, 2},  // a response
        std::vector<int32_t>{8}}) {                   // not in the table
    const auto replies = send({wrong});
    ASSERT_EQ(replies.size(), 1u);
    EXPECT_EQ(replies[0].id, kMsg_command_error);
    EXPECT_EQ(replies[0].args[command_error_args::code], kErrorUnknownCommand);
    EXPECT_EQ(replies[0].args[command_error_args::command_id], wrong[0]);
  }
  const auto replies = send({{kMsg_queue_setpoint, 1, 2}});
  ASSERT_EQ(replies.size(), 1u);
  EXPECT_EQ(replies[0].args[command_error_args::code], kErrorTruncated);
}

TEST_F(ControllerTest, TransmitBufferFullIsCountedNotFatal) {
  wire.full = true;
  BlockWriter writer;
  writer.begin();
  encode_message(writer, kMsg_identify, nullptr, 0);
  const uint8_t length = writer.finish(seq++);
  EXPECT_EQ(fw.receive(writer.data(), length), length);
  wire.full = false;
  const auto counters = send({{kMsg_get_counters}});
  EXPECT_EQ(counters[0].args[counters_args::command_errors],
            2);  // the identify reply, then the ACK sent in its place
}

}  // namespace
}  // namespace braccio::fw
