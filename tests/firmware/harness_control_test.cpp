// The emulator's control records (HARNESS_CHANNEL.md, "Control records"): the codec's round trip
// and its refusals (the link kinds, clear, the twin's servo stall and object slip), a record sent
// by the gateway's send_harness_control through a real socket to the harness's
// HarnessControlServer, and MegaSim's link faults changed at run time.

#include <gtest/gtest.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <string>
#include <thread>

#include "braccio/backends/mega/harness_channel.hpp"
#include "braccio/common/build_paths.hpp"
#include "braccio/model/arm_model.hpp"
#include "braccio/sim/scene.hpp"
#include "harness_channel_server.hpp"
#include "mega_sim.hpp"
#include "physics_coupling.hpp"
#include "sim_host.hpp"

namespace braccio {
namespace {

using gateway::HarnessControl;

TEST(HarnessControl, RoundTripsEveryKind) {
  for (const HarnessControl& c : {HarnessControl{HarnessControl::Kind::kLinkSilence, 0.8, 0.0, 0.0},
                                  HarnessControl{HarnessControl::Kind::kLinkNoise, 0.0, 0.02, 0.01},
                                  HarnessControl{HarnessControl::Kind::kClear, 0.0, 0.0, 0.0}}) {
    const auto bytes = gateway::encode_harness_control(c);
    EXPECT_EQ(bytes.size(), 31u);
    std::string why;
    const auto back = gateway::decode_harness_control(bytes.data(), bytes.size(), &why);
    ASSERT_TRUE(back) << why;
    EXPECT_EQ(back->kind, c.kind);
    EXPECT_EQ(back->duration_s, c.duration_s);
    EXPECT_EQ(back->corrupt_rate, c.corrupt_rate);
    EXPECT_EQ(back->drop_rate, c.drop_rate);
  }
}

TEST(HarnessControl, RefusesBytesThatAreNotOneSayingWhy) {
  const HarnessControl good{HarnessControl::Kind::kLinkNoise, 1.0, 0.02, 0.01};
  const auto bytes = gateway::encode_harness_control(good);
  std::string why;
  for (std::size_t n = 0; n < bytes.size(); ++n)
    EXPECT_FALSE(gateway::decode_harness_control(bytes.data(), n, &why)) << n << " bytes";
  EXPECT_NE(why.find("expected 31"), std::string::npos) << why;
  auto bad = bytes;
  bad[0] ^= 0xff;
  EXPECT_FALSE(gateway::decode_harness_control(bad.data(), bad.size(), &why));
  EXPECT_NE(why.find("magic"), std::string::npos) << why;
  bad = bytes;
  bad[4] = 9;
  EXPECT_FALSE(gateway::decode_harness_control(bad.data(), bad.size(), &why));
  EXPECT_NE(why.find("version"), std::string::npos) << why;
  bad = bytes;
  bad[6] = 7;
  EXPECT_FALSE(gateway::decode_harness_control(bad.data(), bad.size(), &why));
  EXPECT_NE(why.find("kind 7"), std::string::npos) << why;
  const auto refused = [&](HarnessControl c, const std::string& says) {
    const auto b = gateway::encode_harness_control(c);
    EXPECT_FALSE(gateway::decode_harness_control(b.data(), b.size(), &why));
    EXPECT_NE(why.find(says), std::string::npos) << why;
  };
  refused({HarnessControl::Kind::kLinkSilence, 0.0, 0.0, 0.0}, "above 0");
  refused({HarnessControl::Kind::kLinkSilence, 61.0, 0.0, 0.0}, "60 s");
  refused({HarnessControl::Kind::kLinkNoise, std::nan(""), 0.0, 0.0}, "duration");
  refused({HarnessControl::Kind::kLinkNoise, 0.0, 0.6, 0.0}, "0..0.5");
  refused({HarnessControl::Kind::kLinkNoise, 0.0, 0.0, -0.1}, "0..0.5");
}

// Kinds 4 and 5 (the twin's faults) have layouts of their own; the first three keep theirs.
TEST(HarnessControl, RoundTripsAServoStallAndAnObjectSlip) {
  HarnessControl stall{HarnessControl::Kind::kServoStall};
  stall.servo_index = 5;
  auto bytes = gateway::encode_harness_control(stall);
  EXPECT_EQ(bytes.size(), 8u);
  std::string why;
  auto back = gateway::decode_harness_control(bytes.data(), bytes.size(), &why);
  ASSERT_TRUE(back) << why;
  EXPECT_EQ(back->kind, HarnessControl::Kind::kServoStall);
  EXPECT_EQ(back->servo_index, 5);

  HarnessControl slip{HarnessControl::Kind::kObjectSlip};
  slip.object = "ball";
  slip.friction = 0.02;
  bytes = gateway::encode_harness_control(slip);
  EXPECT_EQ(bytes.size(), 16u + 4u);
  back = gateway::decode_harness_control(bytes.data(), bytes.size(), &why);
  ASSERT_TRUE(back) << why;
  EXPECT_EQ(back->kind, HarnessControl::Kind::kObjectSlip);
  EXPECT_EQ(back->object, "ball");
  EXPECT_EQ(back->friction, 0.02);

  // A name of the most bytes the layout carries, and the ends of the friction's range.
  slip.object = std::string(63, 'o');
  for (double friction : {0.0, 1.0}) {
    slip.friction = friction;
    bytes = gateway::encode_harness_control(slip);
    back = gateway::decode_harness_control(bytes.data(), bytes.size(), &why);
    ASSERT_TRUE(back) << why;
    EXPECT_EQ(back->object, slip.object);
    EXPECT_EQ(back->friction, friction);
  }
}

TEST(HarnessControl, RefusesAStallOrASlipOutOfRangeSayingWhy) {
  std::string why;
  HarnessControl stall{HarnessControl::Kind::kServoStall};
  stall.servo_index = 2;
  const auto stall_bytes = gateway::encode_harness_control(stall);
  for (std::size_t n = 0; n < stall_bytes.size(); ++n)
    EXPECT_FALSE(gateway::decode_harness_control(stall_bytes.data(), n, &why)) << n << " bytes";
  auto longer = stall_bytes;
  longer.push_back(0);
  EXPECT_FALSE(gateway::decode_harness_control(longer.data(), longer.size(), &why));
  EXPECT_NE(why.find("(servo stall) of 9 bytes: expected 8"), std::string::npos) << why;
  stall.servo_index = 6;
  auto bytes = gateway::encode_harness_control(stall);
  EXPECT_FALSE(gateway::decode_harness_control(bytes.data(), bytes.size(), &why));
  EXPECT_NE(why.find("servo index 6: expected 0..5"), std::string::npos) << why;
  stall.servo_index = -1;
  EXPECT_THROW(gateway::encode_harness_control(stall), gateway::HarnessChannelError);

  HarnessControl slip{HarnessControl::Kind::kObjectSlip};
  slip.object = "box";
  slip.friction = 0.1;
  const auto slip_bytes = gateway::encode_harness_control(slip);
  for (std::size_t n = 0; n < slip_bytes.size(); ++n)
    EXPECT_FALSE(gateway::decode_harness_control(slip_bytes.data(), n, &why)) << n << " bytes";
  EXPECT_NE(why.find("(object slip) of 18 bytes: expected 19"), std::string::npos) << why;
  longer = slip_bytes;
  longer.push_back('x');
  EXPECT_FALSE(gateway::decode_harness_control(longer.data(), longer.size(), &why));
  EXPECT_NE(why.find("expected 19"), std::string::npos) << why;
  for (double friction : {-0.01, 1.01, std::nan(""), HUGE_VAL}) {
    slip.friction = friction;
    bytes = gateway::encode_harness_control(slip);
    EXPECT_FALSE(gateway::decode_harness_control(bytes.data(), bytes.size(), &why)) << friction;
    EXPECT_NE(why.find("friction"), std::string::npos) << why;
    EXPECT_NE(why.find("expected 0..1"), std::string::npos) << why;
  }
  slip.friction = 0.1;
  slip.object.clear();
  bytes = gateway::encode_harness_control(slip);
  EXPECT_EQ(bytes.size(), 16u);
  EXPECT_FALSE(gateway::decode_harness_control(bytes.data(), bytes.size(), &why));
  EXPECT_NE(why.find("name of 0 bytes: expected 1..63"), std::string::npos) << why;
  // A name past 63 bytes: the encoder will not write one; bytes that say so are refused.
  slip.object = std::string(64, 'o');
  EXPECT_THROW(gateway::encode_harness_control(slip), gateway::HarnessChannelError);
  slip.object = std::string(63, 'o');
  bytes = gateway::encode_harness_control(slip);
  bytes[15] = 64;
  bytes.push_back('o');
  EXPECT_FALSE(gateway::decode_harness_control(bytes.data(), bytes.size(), &why));
  EXPECT_NE(why.find("name of 64 bytes: expected 1..63"), std::string::npos) << why;
  // The gateway's sender says why it cannot encode, never throws.
  slip.object = std::string(64, 'o');
  const auto not_sent = gateway::send_harness_control("/tmp/braccio-no-such.sock", slip);
  ASSERT_TRUE(not_sent);
  EXPECT_NE(not_sent->find("at most 63"), std::string::npos) << *not_sent;
  // An unknown kind past the new ones.
  bytes = stall_bytes;
  bytes[6] = 6;
  EXPECT_FALSE(gateway::decode_harness_control(bytes.data(), bytes.size(), &why));
  EXPECT_NE(why.find("kind 6"), std::string::npos) << why;
}

TEST(HarnessControl, ARecordSentByTheGatewayReachesTheHarness) {
  const std::string path = "/tmp/braccio-control-test-" + std::to_string(getpid()) + ".sock";
  {
    mega_sim::HarnessControlServer server(path);
    EXPECT_TRUE(server.take().empty());
    EXPECT_FALSE(
        gateway::send_harness_control(path, {HarnessControl::Kind::kLinkSilence, 0.5, 0.0, 0.0}));
    EXPECT_FALSE(
        gateway::send_harness_control(path, {HarnessControl::Kind::kLinkNoise, 0.0, 0.02, 0.0}));
    HarnessControl stall{HarnessControl::Kind::kServoStall};
    stall.servo_index = 1;
    EXPECT_FALSE(gateway::send_harness_control(path, stall));
    HarnessControl slip{HarnessControl::Kind::kObjectSlip};
    slip.object = "ball";
    slip.friction = 0.02;
    EXPECT_FALSE(gateway::send_harness_control(path, slip));
    std::vector<HarnessControl> got;
    for (int i = 0; i < 200 && got.size() < 4; ++i) {
      for (const HarnessControl& c : server.take()) got.push_back(c);
      if (got.size() < 4) std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    ASSERT_EQ(got.size(), 4u);
    EXPECT_EQ(got[0].kind, HarnessControl::Kind::kLinkSilence);
    EXPECT_EQ(got[0].duration_s, 0.5);
    EXPECT_EQ(got[1].kind, HarnessControl::Kind::kLinkNoise);
    EXPECT_EQ(got[1].corrupt_rate, 0.02);
    EXPECT_EQ(got[2].kind, HarnessControl::Kind::kServoStall);
    EXPECT_EQ(got[2].servo_index, 1);
    EXPECT_EQ(got[3].kind, HarnessControl::Kind::kObjectSlip);
    EXPECT_EQ(got[3].object, "ball");
    EXPECT_EQ(got[3].friction, 0.02);
  }
  // No harness there (any more): the gateway is told why.
  const auto why =
      gateway::send_harness_control(path, {HarnessControl::Kind::kClear, 0.0, 0.0, 0.0});
  ASSERT_TRUE(why);
  EXPECT_NE(why->find("cannot reach the emulator's control socket"), std::string::npos) << *why;
}

// The twin's faults as the harness applies them between two slices of AVR time: a stalled
// servo, an object's friction, both undone by clear; refusals the harness prints, with why.
TEST(PhysicsCouplingFaults, StallAndSlipReachTheTwinAndClearUndoesThem) {
  const model::ArmModel arm = model::ArmModel::load(braccio::build_paths::urdf());
  const sim::Scene scene = sim::load_scene(braccio::build_paths::scene());
  mega_sim::MegaSim::Options options;
  options.elf = braccio::build_paths::firmware_elf().string();
  mega_sim::MegaSim sim(options);
  mega_sim::PhysicsCoupling physics(sim, arm, scene);
  sim.run_for_s(0.2);
  EXPECT_FALSE(physics.stall_servo(1)) << "M2 not stalled";
  EXPECT_TRUE(physics.twin().servo_stalled(1));
  EXPECT_FALSE(physics.twin().servo_stalled(2));
  EXPECT_FALSE(physics.set_object_friction("ball", 0.02));
  sim.run_for_s(0.1);  // frames step with the fault in place
  EXPECT_TRUE(physics.twin().servo_stalled(1));
  const auto bad_index = physics.stall_servo(6);
  ASSERT_TRUE(bad_index);
  EXPECT_NE(bad_index->find("6"), std::string::npos) << *bad_index;
  const auto unknown = physics.set_object_friction("anvil", 0.1);
  ASSERT_TRUE(unknown);
  EXPECT_NE(unknown->find("anvil"), std::string::npos) << *unknown;
  EXPECT_TRUE(physics.set_object_friction("ball", 1.5));
  physics.clear_faults();
  EXPECT_FALSE(physics.twin().servo_stalled(1));
  sim.run_for_s(0.1);
  EXPECT_FALSE(physics.twin().servo_stalled(1));
}

// Link faults changed at run time reach the bytes from then on, both ways: an identify is
// answered, then not while every byte is dropped, then again once they are set back.
TEST(MegaSimLinkFaults, ChangedAtRunTimeTheyApplyToTheBytesFromThenOn) {
  mega_sim::MegaSim::Options options;
  options.elf = braccio::build_paths::firmware_elf().string();
  mega_sim::MegaSim sim(options);
  fw::testing::SimHost host(sim);
  ASSERT_TRUE(host.wait_for(fw::kMsg_banner, 2.0)) << "no banner";
  host.send({{fw::kMsg_identify}});
  EXPECT_TRUE(host.wait_for(fw::kMsg_identify_reply, 1.0));
  mega_sim::LinkFaults all_dropped;
  all_dropped.drop_rate = 1.0;
  sim.set_link_faults(all_dropped, all_dropped);
  EXPECT_EQ(sim.options().to_host.drop_rate, 1.0);
  host.send({{fw::kMsg_identify}});
  EXPECT_FALSE(host.wait_for(fw::kMsg_identify_reply, 0.3)) << "answered through a dead line";
  sim.set_link_faults({}, {});
  // The host's retransmission gets through now.
  EXPECT_TRUE(host.wait_for(fw::kMsg_identify_reply, 2.0)) << "not answered once set back";
}

}  // namespace
}  // namespace braccio
