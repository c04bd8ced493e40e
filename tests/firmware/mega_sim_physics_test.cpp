// The twin behind the emulated Mega: the firmware ELF in simavr, its pulses driving the Bullet
// twin in lock-step with the AVR's clock (physics_coupling.hpp), and the side channel's record
// and socket (harness_channel.hpp, harness_channel_server.hpp).

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <thread>

#include "braccio/backends/mega/harness_channel.hpp"
#include "braccio/common/build_paths.hpp"
#include "braccio/model/servo_calibration.hpp"
#include "braccio/sim/twin_world.hpp"
#include "braccio_fw/arm.h"
#include "harness_channel_server.hpp"
#include "mega_sim.hpp"
#include "physics_coupling.hpp"
#include "sim_host.hpp"

namespace braccio::mega_sim {
namespace {

using fw::testing::SimHost;
using gateway::HarnessRecord;

constexpr std::uint64_t kFrameCycles = 320000;  // 20 ms at 16 MHz

struct Cell {
  model::ArmModel arm = model::ArmModel::load(braccio::build_paths::urdf());
  sim::Scene scene = sim::load_scene(braccio::build_paths::scene());
};

MegaSim::Options options() {
  MegaSim::Options o;
  o.elf = braccio::build_paths::firmware_elf().string();
  return o;
}

std::uint32_t current_frame(SimHost& host) {
  fw::Message status;
  host.send({{fw::kMsg_get_status}});
  EXPECT_TRUE(host.wait_for(fw::kMsg_status, 0.1, &status)) << "no status";
  return static_cast<std::uint32_t>(status.args[fw::status_args::frame]);
}

TEST(MegaSimPhysics, TheSoftStartShowsAsTheServosShareOfPowerThenFullPower) {
  Cell cell;
  MegaSim sim(options());
  PhysicsCoupling physics(sim, cell.arm, cell.scene);
  std::vector<HarnessRecord> records;
  physics.on_frame([&](const HarnessRecord& r) { records.push_back(r); });
  sim.run_for_s(6.5);
  ASSERT_GT(records.size(), 300u);
  // The Braccio library's soft start: 80 us of 530 until 2 s, 75 of 505 until 6 s, then on
  // (a few of its periods a frame come late behind the pulse interrupts: 14 %, not 15).
  for (const HarnessRecord& r : records) {
    const double t = cycles_to_s(r.avr_cycle);
    if (t > 0.1 && t < 1.9) {
      EXPECT_NEAR(r.servo_power, 80.0 / 530.0, 0.02) << "at " << t << " s";
    } else if (t > 2.1 && t < 5.9) {
      EXPECT_NEAR(r.servo_power, 75.0 / 505.0, 0.02) << "at " << t << " s";
    } else if (t > 6.05) {
      EXPECT_EQ(r.servo_power, 1.0) << "at " << t << " s";
    }
  }
  EXPECT_EQ(physics.twin().servo_power(), 1.0);
  // At home (servo 90, the arm straight up) the weak servos hold it: nothing fell.
  const model::ServoDegrees measured = model::joints_to_servo(cell.arm, records.back().measured);
  for (int i = 0; i < 5; ++i) EXPECT_NEAR(measured[i], 90.0, 0.5) << "M" << i + 1;
  EXPECT_EQ(physics.refused_commands(), 0u) << physics.last_refusal();
}

TEST(MegaSimPhysics, ThePulsesDriveTheTwinFrameByFrameInLockStepWithTheAvrClock) {
  Cell cell;
  MegaSim sim(options());
  PhysicsCoupling physics(sim, cell.arm, cell.scene);
  std::vector<HarnessRecord> records;
  physics.on_frame([&](const HarnessRecord& r) { records.push_back(r); });
  SimHost host(sim);
  host.step(6.2);  // past the soft start
  ASSERT_TRUE(physics.locked());

  // M1 from 90 to 120 servo degrees, 1 degree a frame (50 deg/s), and M4 from 90 to 180, 3 a
  // frame, up to the widest pulse there is (2400 us), then held; each setpoint
  // stamped 10..20 frames ahead of the firmware's clock, as a host streams them.
  const std::uint32_t frame0 = current_frame(host);
  const double t0 = sim.time_s();
  const std::uint32_t start = frame0 + 10;
  for (int j = 1; j <= 30;) {
    const auto now = frame0 + static_cast<std::uint32_t>((sim.time_s() - t0) / 0.02);
    if (start + static_cast<std::uint32_t>(j) > now + 20) {
      host.step(0.002);
      continue;
    }
    host.send({{fw::kMsg_queue_setpoint, static_cast<std::int32_t>(start) + j, 9000 + 100 * j, 9000,
                9000, 9000 + 300 * j, 9000, 7300}});
    ++j;
  }
  const std::size_t before = records.size();
  host.step(1.5);
  ASSERT_GT(records.size(), before + 70);
  for (const fw::Message& m : host.inbox()) {
    EXPECT_NE(m.id, fw::kMsg_setpoint_refused)
        << "frame " << m.args[fw::setpoint_refused_args::frame] << " reason "
        << m.args[fw::setpoint_refused_args::reason];
  }

  // Lock-step: every frame ends exactly 20 ms of AVR cycles after the one before, and the twin's
  // clock is the AVR's since the lock, to the cycle.
  const std::uint64_t origin = records.front().avr_cycle - kFrameCycles;
  for (std::size_t i = 1; i < records.size(); ++i) {
    ASSERT_EQ(records[i].avr_cycle - records[i - 1].avr_cycle, kFrameCycles) << "frame " << i;
    ASSERT_EQ(records[i].frame, records[i - 1].frame + 1);
  }
  EXPECT_EQ(static_cast<std::uint64_t>(std::llround(physics.twin().sim_time_s() * kCpuHz)),
            records.back().avr_cycle - origin);

  // The command is what the pulses meant (0.5 us ticks: 0.05 degree), and the twin got there.
  const HarnessRecord& last = records.back();
  EXPECT_NEAR(last.pulsed_deg[0], 120.0, 0.05);
  for (int i : {1, 2, 4}) EXPECT_NEAR(last.pulsed_deg[i], 90.0, 0.05) << "M" << i + 1;
  EXPECT_NEAR(last.pulsed_deg[3], 180.0, 0.05);
  EXPECT_NEAR(last.pulsed_deg[5], 73.0, 0.05);
  const model::ServoDegrees measured = model::joints_to_servo(cell.arm, last.measured);
  EXPECT_NEAR(measured[0], 120.0, 0.1);

  // Each new width acts from the frame it arrives in: the first twin frame commanded to 91
  // degrees began 2.7..3.7 ms after the first 91-degree pulse rose (every pulse has ended), and
  // from there each frame has the next setpoint, the widest pulses too (none a frame late).
  std::size_t changed = 0;
  while (changed < records.size() && records[changed].pulsed_deg[0] < 90.5) ++changed;
  ASSERT_LT(changed + 30, records.size());
  const double width_91 = 544.0 + 91.0 * (2400.0 - 544.0) / 180.0;
  const auto& pulses = sim.servo(0).pulses;
  const auto first_91 = std::find_if(pulses.begin(), pulses.end(), [&](const Pulse& p) {
    return std::abs(p.width_us() - width_91) < 0.5;
  });
  ASSERT_NE(first_91, pulses.end());
  const std::uint64_t frame_began = records[changed].avr_cycle - kFrameCycles;
  EXPECT_GE(frame_began - first_91->rise_cycle, 43200u) << "2.7 ms at 16 MHz";
  EXPECT_LT(frame_began - first_91->rise_cycle, 59200u) << "3.7 ms at 16 MHz";
  for (int k = 0; k < 30; ++k) {
    const HarnessRecord& r = records[changed + static_cast<std::size_t>(k)];
    EXPECT_NEAR(r.pulsed_deg[0], 91.0 + k, 0.05) << "frame " << k;
    EXPECT_NEAR(r.pulsed_deg[3], 93.0 + 3 * k, 0.05) << "frame " << k;
  }
  EXPECT_EQ(physics.refused_commands(), 0u) << physics.last_refusal();
}

TEST(MegaSimPhysics, AnUnpoweredTwinGoesLimpAndAPoweredOneHolds) {
  Cell cell;
  // The arm reaching out level (shoulder at 150 servo degrees): gravity pulls it down.
  auto reaching = model::servo_to_joints(cell.arm, {90, 150, 90, 90, 90, 73});
  ASSERT_TRUE(reaching);
  sim::TwinWorld powered(cell.arm, cell.scene, *reaching);
  sim::TwinWorld limp(cell.arm, cell.scene, *reaching);
  limp.set_servo_power(0.0);
  powered.run_for(0.5);
  limp.run_for(0.5);
  const double held = model::joints_to_servo(cell.arm, powered.state().measured)[1];
  const double fell = model::joints_to_servo(cell.arm, limp.state().measured)[1];
  EXPECT_NEAR(held, 150.0, 1.0);
  EXPECT_GT(std::abs(fell - 150.0), 10.0) << "a limp shoulder must sag under the arm's weight";
  // Powered again, it climbs back to its command.
  limp.set_servo_power(1.0);
  limp.run_for(2.0);
  EXPECT_NEAR(model::joints_to_servo(cell.arm, limp.state().measured)[1], 150.0, 1.0);
}

HarnessRecord sample_record() {
  HarnessRecord r;
  r.avr_cycle = 123456789;
  r.frame = 42;
  r.servo_power = 0.25;
  r.pulsed = true;
  r.pulsed_deg = {10, 20, 30, 40, 50, 60};
  r.measured << 0.1, -0.2, 0.3, -0.4, 0.5, 0.006;
  r.gripper_opening_m = 0.012;
  r.X_WG.translation() = Eigen::Vector3d(0.1, -0.2, 0.3);
  r.X_WG.linear() = Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  r.twin_ok = false;
  r.twin_fault = "ball blew up";
  gateway::HarnessObject ball{"ball", Eigen::Isometry3d::Identity(), gateway::ObjectGrasp::kHeld};
  ball.X_WO.translation() = Eigen::Vector3d(-0.13, 0.13, 0.02);
  r.objects = {ball, {"box", Eigen::Isometry3d::Identity(), gateway::ObjectGrasp::kDropped}};
  return r;
}

TEST(HarnessRecord, RoundTripsEveryField) {
  const HarnessRecord r = sample_record();
  const auto bytes = gateway::encode_harness_record(r);
  std::string why;
  const auto back = gateway::decode_harness_record(bytes.data(), bytes.size(), &why);
  ASSERT_TRUE(back) << why;
  EXPECT_EQ(back->avr_cycle, r.avr_cycle);
  EXPECT_EQ(back->frame, r.frame);
  EXPECT_EQ(back->servo_power, r.servo_power);
  EXPECT_TRUE(back->pulsed);
  EXPECT_EQ(back->pulsed_deg, r.pulsed_deg);
  EXPECT_EQ(back->measured, r.measured);
  EXPECT_TRUE(back->X_WG.isApprox(r.X_WG, 1e-12));
  EXPECT_FALSE(back->twin_ok);
  EXPECT_EQ(back->twin_fault, "ball blew up");
  ASSERT_EQ(back->objects.size(), 2u);
  EXPECT_EQ(back->objects[0].name, "ball");
  EXPECT_EQ(back->objects[0].grasp, gateway::ObjectGrasp::kHeld);
  EXPECT_TRUE(back->objects[0].X_WO.isApprox(r.objects[0].X_WO, 1e-12));
  EXPECT_EQ(back->objects[1].grasp, gateway::ObjectGrasp::kDropped);
}

TEST(HarnessRecord, RefusesBytesThatAreNotARecordSayingWhy) {
  const auto good = gateway::encode_harness_record(sample_record());
  std::string why;
  // Cut short at every length: never accepted, never read past the end.
  for (std::size_t n = 0; n < good.size(); ++n) {
    EXPECT_FALSE(gateway::decode_harness_record(good.data(), n, &why)) << n << " bytes";
  }
  EXPECT_FALSE(gateway::decode_harness_record(good.data(), 12, &why));
  EXPECT_NE(why.find("expected at least"), std::string::npos) << why;
  auto bad = good;
  bad[0] ^= 0xff;
  EXPECT_FALSE(gateway::decode_harness_record(bad.data(), bad.size(), &why));
  EXPECT_NE(why.find("magic"), std::string::npos) << why;
  bad = good;
  bad.push_back(0);
  EXPECT_FALSE(gateway::decode_harness_record(bad.data(), bad.size(), &why));
  EXPECT_NE(why.find("past the record's end"), std::string::npos) << why;
  // Three objects said, two sent: too few bytes left for a third's name length, pose and grasp.
  bad = good;
  bad[6] = 3;  // the object count, u16 little-endian after the magic and version
  EXPECT_FALSE(gateway::decode_harness_record(bad.data(), bad.size(), &why));
  EXPECT_NE(why.find("3 objects need at least 174 bytes, the record has 123 left"),
            std::string::npos)
      << why;
  HarnessRecord nan = sample_record();
  nan.measured[2] = std::nan("");
  const auto nan_bytes = gateway::encode_harness_record(nan);
  EXPECT_FALSE(gateway::decode_harness_record(nan_bytes.data(), nan_bytes.size(), &why));
  EXPECT_NE(why.find("not finite"), std::string::npos) << why;
}

TEST(HarnessChannel, ARecordPublishedByTheHarnessReachesTheGatewaysReader) {
  const std::string path = "/tmp/braccio-physics-test-" + std::to_string(getpid()) + ".sock";
  HarnessChannelServer server(path);
  gateway::HarnessChannel reader(path);
  server.publish(sample_record());
  std::optional<gateway::HarnessChannel::Latest> latest;
  for (int i = 0; i < 200 && !latest; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
    server.publish(sample_record());  // the first may come before the accept
    latest = reader.latest();
  }
  ASSERT_TRUE(latest) << "nothing arrived in 1 s";
  EXPECT_EQ(latest->record.frame, 42u);
  EXPECT_EQ(reader.records_malformed(), 0u);

  // What the gateway makes of it: the twin's fault makes the state unhealthy, naming it.
  Cell cell;
  gateway::BackendState state;
  reader.fill(cell.arm, state);
  EXPECT_FALSE(state.healthy);
  EXPECT_NE(state.fault.find("ball blew up"), std::string::npos) << state.fault;
  ASSERT_TRUE(state.measured);
  ASSERT_EQ(state.objects.size(), 2u);
  EXPECT_EQ(state.objects[0].grasp, gateway::ObjectGrasp::kHeld);
  EXPECT_NEAR(state.objects[0].X_WO.translation().y(), 0.13, 1e-12);
}

}  // namespace
}  // namespace braccio::mega_sim
