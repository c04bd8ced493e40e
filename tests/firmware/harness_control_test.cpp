// The emulator's control records (HARNESS_CHANNEL.md, "Control records"): the codec's round trip
// and its refusals, a record sent by the gateway's send_harness_control through a real socket to
// the harness's HarnessControlServer, and MegaSim's link faults changed at run time.

#include <gtest/gtest.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <string>
#include <thread>

#include "braccio/backends/mega/harness_channel.hpp"
#include "harness_channel_server.hpp"
#include "mega_sim.hpp"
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

TEST(HarnessControl, ARecordSentByTheGatewayReachesTheHarness) {
  const std::string path = "/tmp/braccio-control-test-" + std::to_string(getpid()) + ".sock";
  {
    mega_sim::HarnessControlServer server(path);
    EXPECT_TRUE(server.take().empty());
    EXPECT_FALSE(
        gateway::send_harness_control(path, {HarnessControl::Kind::kLinkSilence, 0.5, 0.0, 0.0}));
    EXPECT_FALSE(
        gateway::send_harness_control(path, {HarnessControl::Kind::kLinkNoise, 0.0, 0.02, 0.0}));
    std::vector<HarnessControl> got;
    for (int i = 0; i < 200 && got.size() < 2; ++i) {
      for (const HarnessControl& c : server.take()) got.push_back(c);
      if (got.size() < 2) std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    ASSERT_EQ(got.size(), 2u);
    EXPECT_EQ(got[0].kind, HarnessControl::Kind::kLinkSilence);
    EXPECT_EQ(got[0].duration_s, 0.5);
    EXPECT_EQ(got[1].kind, HarnessControl::Kind::kLinkNoise);
    EXPECT_EQ(got[1].corrupt_rate, 0.02);
  }
  // No harness there (any more): the gateway is told why.
  const auto why =
      gateway::send_harness_control(path, {HarnessControl::Kind::kClear, 0.0, 0.0, 0.0});
  ASSERT_TRUE(why);
  EXPECT_NE(why->find("cannot reach the emulator's control socket"), std::string::npos) << *why;
}

// Link faults changed at run time reach the bytes from then on, both ways: an identify is
// answered, then not while every byte is dropped, then again once they are set back.
TEST(MegaSimLinkFaults, ChangedAtRunTimeTheyApplyToTheBytesFromThenOn) {
  mega_sim::MegaSim::Options options;
  options.elf = BRACCIO_FW_ELF;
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
