// The firmware ELF itself, in simavr: pulses, soft start, the link, the watchdog and the guard.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <iterator>
#include <map>

#include "braccio/common/build_paths.hpp"
#include "braccio_fw/arm.h"
#include "braccio_fw/pulse_width.h"
#include "mega_sim.hpp"
#include "sim_host.hpp"

namespace braccio::fw {
namespace {

using mega_sim::MegaSim;
using testing::SimHost;

constexpr uint64_t kFrameCycles = 320000;  // 20 ms at 16 MHz

MegaSim::Options options() {
  MegaSim::Options o;
  o.elf = braccio::build_paths::firmware_elf().string();
  return o;
}

double expected_us(int16_t cdeg) { return pulse_ticks(cdeg) / 2.0; }

TEST(MegaSim, BootsWithTheBannerAndPulsesTheHomePose) {
  MegaSim sim(options());
  SimHost host(sim);
  Message banner;
  ASSERT_TRUE(host.wait_for(kMsg_banner, 0.1, &banner));
  EXPECT_EQ(static_cast<uint32_t>(banner.args[banner_args::command_hash]), kCommandTableHash);
  host.step(0.2);
  for (int c = 0; c < kServoCount; ++c) {
    const auto& pulses = sim.servo(c).pulses;
    ASSERT_GE(pulses.size(), 8u) << "M" << c + 1;
    for (size_t i = 2; i < pulses.size(); ++i) {  // the first period starts the timers
      EXPECT_NEAR(pulses[i].width_us(), expected_us(kServoHomeCdeg[c]), 1.0) << "M" << c + 1;
      EXPECT_NEAR(static_cast<double>(pulses[i].rise_cycle - pulses[i - 1].rise_cycle),
                  static_cast<double>(kFrameCycles), 16.0)
          << "M" << c + 1 << ": 20 ms apart within 1 us";
    }
  }
}

// The motion the streaming tests play: every servo swings about its home within its range
// and well within its speed, so nothing is refused.
std::vector<int32_t> motion(int frame) {
  std::vector<int32_t> cdeg(kServoCount);
  for (int c = 0; c < kServoCount; ++c) {
    const double phase = 2 * M_PI * 0.5 * frame * 0.02 + c;
    const double span = (kServoHighCdeg[c] - kServoLowCdeg[c]) * 0.3;
    const double centre = std::min<double>(kServoHomeCdeg[c], kServoHighCdeg[c] - span);
    cdeg[static_cast<size_t>(c)] =
        static_cast<int32_t>(std::lround(centre + span * std::sin(phase)));
  }
  return cdeg;
}

std::vector<int32_t> setpoint(uint32_t frame, const std::vector<int32_t>& cdeg) {
  std::vector<int32_t> m = {kMsg_queue_setpoint, static_cast<int32_t>(frame)};
  m.insert(m.end(), cdeg.begin(), cdeg.end());
  return m;
}

uint32_t current_frame(SimHost& host) {
  Message status;
  for (int attempt = 0; attempt < 10; ++attempt) {  // a reply may be lost on a faulty line
    host.send({{kMsg_get_status}});
    if (host.wait_for(kMsg_status, 0.1, &status))
      return static_cast<uint32_t>(status.args[status_args::frame]);
  }
  ADD_FAILURE() << "no status in 10 tries";
  return 0;
}

struct StreamResult {
  std::map<uint32_t, std::vector<int32_t>> sent;  // stamp -> cdeg
  uint32_t first = 0;
  uint32_t last = 0;
};

// Streams `frames` setpoints of motion(), `lead` frames ahead of the firmware's clock; `busy`
// adds a get_status and a get_counters to every block so that both directions stay busy.
StreamResult stream(MegaSim& sim, SimHost& host, int frames, int lead, bool busy = true) {
  StreamResult r;
  const uint32_t f0 = current_frame(host);
  const double t0 = sim.time_s();
  r.first = f0 + static_cast<uint32_t>(lead);  // the first one as far ahead as the rest
  r.last = r.first + static_cast<uint32_t>(frames) - 1;
  for (uint32_t f = r.first; f <= r.last;) {
    const auto now = f0 + static_cast<uint32_t>((sim.time_s() - t0) / 0.02);
    if (f > now + static_cast<uint32_t>(lead)) {
      host.step(0.002);
      continue;
    }
    const auto cdeg = motion(static_cast<int>(f));
    r.sent[f] = cdeg;
    if (busy) {
      host.send({setpoint(f, cdeg), {kMsg_get_status}, {kMsg_get_counters}});
    } else {
      host.send({setpoint(f, cdeg)});
    }
    ++f;
  }
  // Until every setpoint has played, and a little more, keeping the link (and its watchdog)
  // alive as a host does.
  for (int i = 0; i < lead / 5 + 2; ++i) {
    host.send({{kMsg_get_status}});
    host.step(0.1);
  }
  return r;
}

// Checks every recorded pulse against the setpoint of its frame: after a fixed lag (the
// frame a setpoint plays in, then the next period's pulse), each width must be that of the
// latest setpoint stamped at or before its frame, within 1 us. Returns the worst error, us.
double check_pulses_follow(const MegaSim& sim, const StreamResult& r) {
  const auto& reference = sim.servo(0).pulses;
  EXPECT_FALSE(reference.empty());
  const uint64_t base = reference.front().rise_cycle;
  const auto period_of = [&](uint64_t rise) {
    return static_cast<int64_t>(std::llround(static_cast<double>(rise - base) / kFrameCycles));
  };
  // The lag: the first M1 pulse that differs from home belongs to the first setpoint that does.
  int64_t lag = -1;
  for (const auto& [stamp, cdeg] : r.sent) {
    if (std::abs(expected_us(static_cast<int16_t>(cdeg[0])) - expected_us(kServoHomeCdeg[0])) < 2)
      continue;
    for (const auto& p : reference) {
      if (std::abs(p.width_us() - expected_us(kServoHomeCdeg[0])) > 1.5) {
        lag = period_of(p.rise_cycle) - stamp;
        break;
      }
    }
    break;
  }
  EXPECT_GE(lag, 0) << "no pulse ever followed the setpoints";
  double worst = 0.0;
  int checked = 0;
  for (int c = 0; c < kServoCount; ++c) {
    for (const auto& p : sim.servo(c).pulses) {
      const int64_t frame = period_of(p.rise_cycle) - lag;
      if (frame < static_cast<int64_t>(r.first)) continue;
      const auto it = r.sent.upper_bound(static_cast<uint32_t>(frame));
      const double want =
          expected_us(static_cast<int16_t>(std::prev(it)->second[static_cast<size_t>(c)]));
      const double error = std::abs(p.width_us() - want);
      worst = std::max(worst, error);
      ++checked;
      EXPECT_LE(error, 1.0) << "M" << c + 1 << " frame " << frame << ": " << p.width_us()
                            << " us, the setpoint asks " << want << " us; it rose "
                            << static_cast<double>((p.rise_cycle - base) % kFrameCycles) / 16.0
                            << " us into its period";
    }
  }
  EXPECT_GT(checked, static_cast<int>(r.sent.size()) * kServoCount * 9 / 10);
  return worst;
}

TEST(MegaSim, EveryPulseIsWithin1usOfItsSetpointWhileTheLinkIsBusy) {
  MegaSim sim(options());
  SimHost host(sim);
  ASSERT_TRUE(host.wait_for(kMsg_banner, 0.1));
  const StreamResult r = stream(sim, host, 150, 20);
  const double worst = check_pulses_follow(sim, r);
  std::printf(
      "pulses follow 150 setpoints on 6 servos, worst error %.3f us; %llu blocks sent, "
      "round trip %.1f ms\n",
      worst, static_cast<unsigned long long>(host.health().blocks_sent),
      host.health().last_rtt_s * 1000);
  Message counters;
  host.send({{kMsg_get_counters}});
  ASSERT_TRUE(host.wait_for(kMsg_counters, 0.5, &counters));
  EXPECT_EQ(counters.args[counters_args::bad_blocks], 0) << "bad blocks on a clean line";
  EXPECT_EQ(counters.args[counters_args::rx_overflows], 0) << "receive overflows";
  EXPECT_EQ(counters.args[counters_args::refused_setpoints], 0) << "refused setpoints";
  EXPECT_EQ(counters.args[counters_args::late_frames], 0) << "late frames";
}

TEST(MegaSim, WithOnePercentOfBytesCorruptedAndOneDroppedNoPulseIsWrong) {
  MegaSim::Options o = options();
  o.to_firmware = {0.01, 0.01, 0.0};
  o.to_host = {0.01, 0.01, 0.0};
  // Another fault pattern: BRACCIO_FAULT_SEED=N (it passed on 2026, 1, 5, 6, 7, 99, 12345).
  o.seed = std::getenv("BRACCIO_FAULT_SEED")
               ? static_cast<std::uint32_t>(std::atoi(std::getenv("BRACCIO_FAULT_SEED")))
               : 2026;
  MegaSim sim(o);
  SimHost host(sim);
  host.step(0.05);  // the banner itself may be hit: wait as a host would, then go
  const StreamResult r = stream(sim, host, 150, 25, false);
  const double worst = check_pulses_follow(sim, r);
  std::map<int, int> refusals;  // reason -> count, of the refusals that reached the host
  for (const Message& m : host.inbox()) {
    if (m.id == kMsg_setpoint_refused) ++refusals[m.args[setpoint_refused_args::reason]];
  }
  for (const auto& [reason, count] : refusals) {
    std::printf("refused for reason %d: %d setpoints\n", reason, count);
  }
  // The last word: fresh counters and status (asked again while a reply is lost).
  Message counters, status;
  for (int i = 0;
       i < 10 && (counters.argc != counters_args::kCount || status.argc != status_args::kCount);
       ++i) {
    host.inbox().clear();
    host.send({{kMsg_get_counters}, {kMsg_get_status}});
    host.wait_for(kMsg_counters, 0.2, &counters);
    host.wait_for(kMsg_status, 0.05, &status);
  }
  ASSERT_EQ(counters.argc, counters_args::kCount);
  ASSERT_EQ(status.argc, status_args::kCount);
  EXPECT_EQ(static_cast<uint32_t>(status.args[status_args::last_played_frame]), r.last)
      << "the last setpoint was played";
  EXPECT_EQ(status.args[status_args::flags] & (kFlagEstop | kFlagWatchdog), 0)
      << "flags " << status.args[status_args::flags];
  std::printf(
      "with 1%% corrupted and 1%% dropped each way: worst pulse error %.3f us; %d blocks, "
      "%d retransmitted; firmware saw %d bad blocks, %d out of sequence, sent %d NAKs\n",
      worst, static_cast<int>(host.health().blocks_sent),
      static_cast<int>(host.health().retransmitted), counters.args[counters_args::bad_blocks],
      counters.args[counters_args::out_of_sequence], counters.args[counters_args::naks_sent]);
  std::printf("counters:");
  for (int i = 0; i < 8; ++i) std::printf(" %d", counters.args[i]);
  std::printf("\n");
  EXPECT_GT(
      counters.args[counters_args::bad_blocks] + counters.args[counters_args::out_of_sequence], 0)
      << "the faults must have hit something";
  EXPECT_EQ(counters.args[counters_args::refused_setpoints], 0)
      << "refused setpoints: every one is played";
  EXPECT_EQ(counters.args[counters_args::late_frames], 0) << "late frames";
}

TEST(MegaSim, SoftStartRampsPin12AsTheBraccioLibrary) {
  MegaSim sim(options());
  sim.run_for_s(6.3);
  const auto& edges = sim.power().edges;
  ASSERT_GT(edges.size(), 100u);
  ASSERT_TRUE(edges.front().second) << "the soft start begins with an on time";
  const uint64_t start = edges.front().first;
  // Per stage and level: the sum and count of the times, and the worst single one. A single
  // edge may wait behind a software servo edge, which owns the CPU for up to 40 us before it
  // (the library's own soft start is held up by the Servo library's ISR the same way); the
  // mean must be the library's to within 1 us.
  double sum[2][2] = {}, worst = 0.0;
  int count[2][2] = {};
  for (size_t i = 0; i + 1 < edges.size(); ++i) {
    const double at_s = mega_sim::cycles_to_s(edges[i].first - start);
    const double us = static_cast<double>(edges[i + 1].first - edges[i].first) / 16.0;
    const bool on = edges[i].second;
    // The stage is decided at the start of an on time; its off time belongs to it.
    const int stage = on ? (at_s < 2.0 ? 0 : 1) : (at_s < 2.0 + 0.0001 ? 0 : 1);
    const double want = stage == 0 ? (on ? 80 : 450) : (on ? 75 : 430);
    const double alt = on ? want : 450;  // an off time just past 2 s may still be stage 0's
    const double error = std::min(std::abs(us - want), std::abs(us - alt));
    worst = std::max(worst, error);
    EXPECT_LE(error, 45.0) << (on ? "on" : "off") << " time at " << at_s << " s: " << us << " us";
    if (error == std::abs(us - want)) {
      sum[stage][on] += us;
      ++count[stage][on];
    }
  }
  const double means[2][2] = {{450, 80}, {430, 75}};
  for (int stage = 0; stage < 2; ++stage) {
    for (int on = 0; on < 2; ++on) {
      ASSERT_GT(count[stage][on], 1000);
      EXPECT_NEAR(sum[stage][on] / count[stage][on], means[stage][on], 1.0)
          << "stage " << stage + 1 << (on ? " on" : " off") << " time";
    }
  }
  ASSERT_TRUE(edges.back().second) << "pin 12 ends on";
  const double end_s = mega_sim::cycles_to_s(edges.back().first - start);
  EXPECT_NEAR(end_s, 6.0, 0.001) << "on for good after 6 s";
  EXPECT_TRUE(sim.power().high);
  std::printf(
      "soft start: %zu edges; mean on/off %.2f/%.2f us then %.2f/%.2f us; worst single "
      "time off by %.1f us; on for good at %.4f s\n",
      edges.size(), sum[0][1] / count[0][1], sum[0][0] / count[0][0], sum[1][1] / count[1][1],
      sum[1][0] / count[1][0], worst, end_s);
}

TEST(MegaSim, WatchdogHoldsWithin500msOfSilence) {
  MegaSim sim(options());
  SimHost host(sim);
  ASSERT_TRUE(host.wait_for(kMsg_banner, 0.1));
  const uint32_t f = current_frame(host);
  auto pose = motion(0);
  for (int c = 0; c < kServoCount; ++c) pose[static_cast<size_t>(c)] = kServoHomeCdeg[c];
  pose[0] += 300;
  host.send({setpoint(f + 5, pose)});
  for (uint32_t k = 1; k <= 40; ++k) host.send({setpoint(f + 60 + k, pose)});  // queued ahead
  host.step(0.02);
  ASSERT_TRUE(host.idle());
  const double silent_from = host.health().last_ack_s;
  Message hold;
  ASSERT_TRUE(host.wait_for(kMsg_hold_event, 1.0, &hold));
  const double after = sim.time_s() - silent_from;
  EXPECT_EQ(hold.args[hold_event_args::reason], kHoldWatchdog);
  EXPECT_LE(after, 0.5 + 0.002) << "hold reported " << after << " s after the last block";
  EXPECT_GE(after, 0.46);
  sim.clear_pulses();
  host.step(1.5);  // past the frames queued ahead: they were dropped, the arm holds
  for (int c = 0; c < kServoCount; ++c) {
    ASSERT_FALSE(sim.servo(c).pulses.empty());
    for (const auto& p : sim.servo(c).pulses) {
      EXPECT_NEAR(p.width_us(), expected_us(static_cast<int16_t>(pose[static_cast<size_t>(c)])),
                  1.0)
          << "M" << c + 1 << " must hold, not go limp or move";
    }
  }
  std::printf("watchdog: hold reported %.1f ms after the last block\n", after * 1000);
}

TEST(MegaSim, FloorGuardRefusesAndTheArmNeverGoesThere) {
  MegaSim sim(options());
  SimHost host(sim);
  ASSERT_TRUE(host.wait_for(kMsg_banner, 0.1));
  const uint32_t f = current_frame(host);
  const std::vector<int32_t> through_table = {9000, 16500, 18000, 0, 9000, 7300};
  host.send({setpoint(f + 40, through_table)});
  Message refused;
  ASSERT_TRUE(host.wait_for(kMsg_setpoint_refused, 0.1, &refused));
  EXPECT_EQ(refused.args[setpoint_refused_args::reason], kRefusedFloorGuard);
  host.step(1.0);
  for (const auto& p : sim.servo(1).pulses) {
    EXPECT_NEAR(p.width_us(), expected_us(kServoHomeCdeg[1]), 1.0) << "M2 never moves";
  }
}

}  // namespace
}  // namespace braccio::fw
