// Faults on demand (InjectFault), through a real braccio-gateway process over TCP, each reaching
// the client as the real fault would. On the twin (paced to the wall clock, so that a fault
// lands mid-job): a stalled servo fails the job naming it and the arm holds; CLEAR undoes it; a
// ball whose friction is lowered during the carry is dropped. On the firmware in simavr: a
// silent link fails the job naming the link, telemetry says it is down, and the backend
// reconnects; link noise at 2 % is retransmitted through and the job succeeds; the faults only
// a twin makes are refused naming it. With the twin behind the emulator (mega-physics), the
// stall and the slip are made by the harness's twin and reach the client as on the twin backend.
// Each gateway's config is written by the test (faults: {injection: true}); no shipped config
// enables them.

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <thread>

#include "braccio/client/client.hpp"
#include "braccio/common/build_paths.hpp"
#include "gateway_process.hpp"
#include "test_support.hpp"

using namespace braccio;
using namespace braccio::testing;
using namespace std::chrono_literals;

namespace {

const std::string kAssets = build_paths::assets().string();

std::string twin_config() {
  return "arm: {urdf: " + kAssets + "/braccio.urdf}\n" +
         "backend: {kind: twin, twin: {scene: " + kAssets +
         "/scenes/default.yaml, pacing: realtime}}\n"
         "log: {level: warn}\n"
         "faults: {injection: true}\n";
}

std::string mega_sim_config() {
  return "arm: {urdf: " + kAssets + "/braccio.urdf}\n" +
         "backend: {kind: mega, mega: {emulator: {}}}\n"
         "log: {level: warn}\n"
         "faults: {injection: true}\n";
}

// The firmware in the loop (as assets/config/mega-physics.yaml): the emulator with the twin's
// physics behind it, the dry run on the default scene.
std::string mega_physics_config() {
  const std::string scene = kAssets + "/scenes/default.yaml";
  return "arm: {urdf: " + kAssets + "/braccio.urdf}\n" +
         "backend: {kind: mega, mega: {emulator: {scene: " + scene + "}, cell_scene: " + scene +
         "}}\n"
         "log: {level: warn}\n"
         "faults: {injection: true}\n";
}

const v1::JobSpec kBallPickPlace =
    pick_place(point(-130, -130, 20), point(-130, 130, 20), v1::OBJECT_KIND_BALL);

// A gateway on a config the test writes to a file of its own.
class FaultGateway : public ::testing::Test {
 protected:
  void start(const std::string& yaml) {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    config_ = std::filesystem::temp_directory_path() /
              ("braccio-faults-" + std::to_string(getpid()) + "-" + info->name() + ".yaml");
    std::ofstream(config_) << yaml;
    gateway_ = std::make_unique<GatewayProcess>(build_paths::gateway(), config_.string());
  }
  void TearDown() override {
    gateway_.reset();  // stopped with SIGTERM; GatewayProcess fails the test unless it exits 0
    std::error_code ignored;
    std::filesystem::remove(config_, ignored);
  }
  std::unique_ptr<Client> connect(const std::string& name) {
    return Client::connect("127.0.0.1", gateway_->port(), name);
  }

  static v1::ServerMessage inject(Client& c, const v1::InjectFault& f) {
    v1::ClientMessage m;
    *m.mutable_inject_fault() = f;
    return c.request(m);
  }
  static v1::InjectFault stall(const std::string& channel) {
    v1::InjectFault f;
    f.set_kind(v1::FAULT_KIND_SERVO_STALL);
    f.set_channel(channel);
    return f;
  }
  static v1::InjectFault clear() {
    v1::InjectFault f;
    f.set_kind(v1::FAULT_KIND_CLEAR);
    return f;
  }
  /// Waits for the job's event in `phase` (RUNNING); false if it ended or 30 s passed first.
  static bool wait_phase(Client& c, std::uint64_t job_id, const std::string& phase) {
    const auto deadline = std::chrono::steady_clock::now() + 30s;
    while (std::chrono::steady_clock::now() < deadline) {
      auto e = c.next_job_event(1s);
      if (!e || e->job().job_id() != job_id) continue;
      if (e->job().state() == v1::JOB_STATE_RUNNING && e->job().phase() == phase) return true;
      if (e->job().state() != v1::JOB_STATE_RUNNING && e->job().state() != v1::JOB_STATE_QUEUED)
        return false;
    }
    return false;
  }

  /// The arm holds after a failure: once what was queued before it has played out (the frames
  /// streamed ahead, till the hold reaches the backend), for 25 telemetry frames its commanded
  /// pose stays put (to `commanded_slack_deg`: the Mega reports a played setpoint's pose or the
  /// firmware's, rounded to 0.01 deg) and, where the backend measures joints, so does the
  /// measured arm, within `measured_slack_deg`, with the servos powered (healthy: never limp).
  static void expect_arm_holds(Client& c, double commanded_slack_deg, double measured_slack_deg) {
    // Until the commanded pose has been still for 0.2 s (at most 3 s): how long the arm went on
    // after the failure is printed, not asserted.
    const auto failed_at = std::chrono::steady_clock::now();
    auto still_since = failed_at;
    std::optional<v1::Telemetry> previous;
    while (std::chrono::steady_clock::now() - still_since < 200ms &&
           std::chrono::steady_clock::now() - failed_at < 3s) {
      auto t = c.next_telemetry(1s);
      if (!t || t->commanded_servo_deg_size() != 6) continue;
      bool moved = !previous;
      for (int i = 0; i < 6 && previous; ++i) {
        moved |= std::abs(t->commanded_servo_deg(i) - previous->commanded_servo_deg(i)) >
                 commanded_slack_deg;
      }
      if (moved) still_since = std::chrono::steady_clock::now();
      previous = t;
    }
    std::printf("the commanded pose was still %.0f ms after the failure was seen\n",
                std::chrono::duration<double, std::milli>(still_since - failed_at).count());
    auto first = c.next_telemetry(2s);
    ASSERT_TRUE(first);
    std::optional<v1::Telemetry> last;
    for (int k = 0; k < 25; ++k) {
      auto t = c.next_telemetry(1s);
      if (!t) continue;
      last = t;
      EXPECT_TRUE(t->health().ok()) << t->health().fault();
    }
    ASSERT_TRUE(last);
    ASSERT_EQ(last->commanded_servo_deg_size(), 6);
    for (int i = 0; i < 6; ++i) {
      EXPECT_NEAR(last->commanded_servo_deg(i), first->commanded_servo_deg(i), commanded_slack_deg)
          << "M" << i + 1;
    }
    if (last->measured_servo_deg_size() == 6 && first->measured_servo_deg_size() == 6) {
      for (int i = 0; i < 5; ++i) {
        EXPECT_NEAR(last->measured_servo_deg(i), first->measured_servo_deg(i), measured_slack_deg)
            << "M" << i + 1 << " moved while the arm should hold";
      }
    }
  }

  /// On the started gateway: the ball's friction lowered to 0.02 in the carry fails the pick
  /// OBJECT_DROPPED naming the ball, and telemetry says the same, measured (never predicted):
  /// the ball is out of the gripper. Returns the client, subscribed.
  std::unique_ptr<Client> expect_a_slip_in_the_carry_drops_the_ball(const std::string& name) {
    auto c = connect(name);
    c->subscribe(50);
    auto r = c->submit(kBallPickPlace);
    EXPECT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
    EXPECT_TRUE(wait_phase(*c, r.job_id(), "transfer"));
    v1::InjectFault slip;
    slip.set_kind(v1::FAULT_KIND_OBJECT_SLIP);
    slip.set_object("ball");
    slip.set_friction(0.02);
    EXPECT_TRUE(inject(*c, slip).has_ack());
    const v1::Job j = c->wait_job(r.job_id(), 60s);
    EXPECT_EQ(j.state(), v1::JOB_STATE_FAILED) << j.DebugString();
    EXPECT_EQ(j.error().code(), v1::OBJECT_DROPPED) << j.error().message();
    EXPECT_NE(j.error().message().find("ball"), std::string::npos) << j.error().message();
    std::optional<v1::Telemetry> t;
    for (int k = 0; k < 3; ++k) t = c->next_telemetry(1s);
    EXPECT_TRUE(t);
    bool ball_out = false;
    const v1::Telemetry last = t.value_or(v1::Telemetry());
    for (const auto& o : last.objects()) {
      if (o.name() == "ball") {
        EXPECT_FALSE(o.predicted()) << "the backend measures it";
        ball_out = o.grasp() != v1::GRASP_STATE_HELD && o.grasp() != v1::GRASP_STATE_SLIPPING;
      }
    }
    EXPECT_TRUE(ball_out);
    return c;
  }

  std::filesystem::path config_;
  std::unique_ptr<GatewayProcess> gateway_;
};

// --- The twin ---------------------------------------------------------------------------------

TEST_F(FaultGateway, TheTwinSaysWhatItMakesAndRefusesLinkFaultsNamingTheMega) {
  start(twin_config());
  auto c = connect("faults");
  const auto& listed = c->welcome().capabilities().injectable_faults();
  ASSERT_EQ(listed.size(), 3);
  EXPECT_EQ(listed[0], v1::FAULT_KIND_SERVO_STALL);
  EXPECT_EQ(listed[1], v1::FAULT_KIND_OBJECT_SLIP);
  EXPECT_EQ(listed[2], v1::FAULT_KIND_CLEAR);
  v1::InjectFault silence;
  silence.set_kind(v1::FAULT_KIND_LINK_SILENCE);
  silence.set_duration_ms(500);
  const v1::ServerMessage r = inject(*c, silence);
  ASSERT_TRUE(r.has_error()) << r.DebugString();
  EXPECT_EQ(r.error().code(), v1::FAULT_INJECTION_DISABLED);
  EXPECT_NE(r.error().message().find("the Mega backend on its emulator"), std::string::npos)
      << r.error().message();
}

// What the tracking check's threshold (10 servo degrees for 0.3 s, supervision.hpp) is measured
// against: the twin's servos' lag behind their command on normal jobs (a pick and place of the
// ball, and a joint move at full speed), printed: its peak, below the threshold, and the longest
// it stays above half the threshold.
TEST_F(FaultGateway, TheTwinsNormalTrackingErrorStaysInsideTheStallCheck) {
  start(twin_config());
  auto c = connect("tracking");
  c->subscribe(100);
  double worst = 0.0;
  int worst_joint = 0;
  double longest_above_half_s = 0.0;
  for (const v1::JobSpec& spec : {kBallPickPlace, joint_move({30, 130, 40, 150, 20, 73}, 1.0)}) {
    auto r = c->submit(spec);
    ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
    const auto deadline = std::chrono::steady_clock::now() + 30s;
    bool seen = false;
    double above_since_s = -1.0;
    while (std::chrono::steady_clock::now() < deadline) {
      auto t = c->next_telemetry(1s);
      if (!t) continue;
      if (t->job_id() != r.job_id()) {
        if (seen) break;
        continue;
      }
      seen = true;
      ASSERT_EQ(t->measured_servo_deg_size(), 6);
      bool above_half = false;
      for (int i = 0; i < 5; ++i) {
        const double off = std::abs(t->measured_servo_deg(i) - t->commanded_servo_deg(i));
        if (off > worst) {
          worst = off;
          worst_joint = i + 1;
        }
        above_half |= off > 5.0;
      }
      if (above_half && above_since_s < 0.0) above_since_s = t->sim_time_s();
      if (!above_half) above_since_s = -1.0;
      if (above_since_s >= 0.0)
        longest_above_half_s = std::max(longest_above_half_s, t->sim_time_s() - above_since_s);
    }
    EXPECT_EQ(c->wait_job(r.job_id(), 30s).state(), v1::JOB_STATE_SUCCEEDED);
  }
  std::printf(
      "twin tracking: worst |measured - commanded| %.2f servo deg (M%d), above 5 deg for at most "
      "%.2f s\n",
      worst, worst_joint, longest_above_half_s);
  RecordProperty("worst_tracking_error_deg", std::to_string(worst));
  EXPECT_LT(worst, 10.0) << "M" << worst_joint << ": a normal job would trip the stall check";
}

TEST_F(FaultGateway, AServoStalledMidPickPlaceFailsTheJobNamingItAndTheArmHolds) {
  start(twin_config());
  auto c = connect("stall");
  c->subscribe(50);
  auto r = c->submit(kBallPickPlace);
  ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
  ASSERT_TRUE(wait_phase(*c, r.job_id(), "descend"));
  ASSERT_TRUE(inject(*c, stall("M2")).has_ack());
  const v1::Job j = c->wait_job(r.job_id(), 30s);
  ASSERT_EQ(j.state(), v1::JOB_STATE_FAILED) << j.DebugString();
  EXPECT_EQ(j.error().code(), v1::BACKEND_FAULT) << j.error().message();
  EXPECT_NE(j.error().message().find("M2 is not following"), std::string::npos)
      << j.error().message();
  EXPECT_NE(j.error().message().find("stalled or blocked servo"), std::string::npos);
  EXPECT_NE(j.phase(), "approach") << "failed before the stall";

  // The arm holds: the commanded pose stays where the failure left it, frame after frame.
  c->next_telemetry(0ms);
  auto first = c->next_telemetry(2s);
  ASSERT_TRUE(first);
  std::optional<v1::Telemetry> last;
  for (int k = 0; k < 25; ++k) {
    if (auto t = c->next_telemetry(1s)) last = t;
  }
  ASSERT_TRUE(last);
  ASSERT_EQ(last->commanded_servo_deg_size(), 6);
  for (int i = 0; i < 6; ++i)
    EXPECT_EQ(last->commanded_servo_deg(i), first->commanded_servo_deg(i)) << "M" << i + 1;
  EXPECT_TRUE(last->health().ok()) << last->health().fault();

  // Cleared, the servo follows again: the next job succeeds.
  ASSERT_TRUE(inject(*c, clear()).has_ack());
  auto next = c->submit(home());
  ASSERT_EQ(next.state(), v1::JOB_STATE_QUEUED) << next.error().message();
  const v1::Job h = c->wait_job(next.job_id(), 30s);
  EXPECT_EQ(h.state(), v1::JOB_STATE_SUCCEEDED) << h.error().message();
}

TEST_F(FaultGateway, AStallLastsUntilClearThenTheSameJobSucceeds) {
  start(twin_config());
  auto c = connect("clear");
  ASSERT_TRUE(inject(*c, stall("M3")).has_ack());
  const v1::JobSpec move = joint_move({90, 90, 130, 90, 90, 73}, 1.0);
  auto r = c->submit(move);
  ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
  const v1::Job failed = c->wait_job(r.job_id(), 30s);
  EXPECT_EQ(failed.state(), v1::JOB_STATE_FAILED);
  EXPECT_NE(failed.error().message().find("M3 is not following"), std::string::npos)
      << failed.error().message();
  ASSERT_TRUE(inject(*c, clear()).has_ack());
  auto again = c->submit(move);
  ASSERT_EQ(again.state(), v1::JOB_STATE_QUEUED) << again.error().message();
  const v1::Job done = c->wait_job(again.job_id(), 30s);
  EXPECT_EQ(done.state(), v1::JOB_STATE_SUCCEEDED) << done.error().message();
}

TEST_F(FaultGateway, ABallWhoseFrictionIsLoweredDuringTheCarryIsDropped) {
  start(twin_config());
  expect_a_slip_in_the_carry_drops_the_ball("slip");
}

TEST_F(FaultGateway, OnTheEmulatorOnlyLinkFaultsAreMadeAndAStallIsRefusedNamingTheTwin) {
  start(mega_sim_config());
  auto c = connect("mega");
  const auto& listed = c->welcome().capabilities().injectable_faults();
  ASSERT_EQ(listed.size(), 3);
  EXPECT_EQ(listed[0], v1::FAULT_KIND_LINK_SILENCE);
  EXPECT_EQ(listed[1], v1::FAULT_KIND_LINK_NOISE);
  EXPECT_EQ(listed[2], v1::FAULT_KIND_CLEAR);
  const v1::ServerMessage r = inject(*c, stall("M2"));
  ASSERT_TRUE(r.has_error()) << r.DebugString();
  EXPECT_EQ(r.error().code(), v1::FAULT_INJECTION_DISABLED);
  EXPECT_NE(r.error().message().find("the twin backend"), std::string::npos) << r.error().message();
}

TEST_F(FaultGateway, ASilentLinkFailsTheJobNamingTheLinkAndTheBackendReconnects) {
  start(mega_sim_config());
  auto c = connect("silence");
  c->subscribe(50);
  auto r = c->submit(joint_move({20, 90, 90, 90, 90, 73}, 0.1));
  ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
  ASSERT_TRUE(wait_phase(*c, r.job_id(), "move")) << "the job never ran";
  std::this_thread::sleep_for(300ms);
  v1::InjectFault silence;
  silence.set_kind(v1::FAULT_KIND_LINK_SILENCE);
  silence.set_duration_ms(2000);
  ASSERT_TRUE(inject(*c, silence).has_ack());
  const v1::Job j = c->wait_job(r.job_id(), 5s);
  EXPECT_EQ(j.state(), v1::JOB_STATE_FAILED);
  EXPECT_EQ(j.error().code(), v1::BACKEND_FAULT) << j.error().message();
  EXPECT_NE(j.error().message().find("link"), std::string::npos) << j.error().message();
  // Telemetry says the link is down...
  bool down = false;
  const auto deadline = std::chrono::steady_clock::now() + 3s;
  while (!down && std::chrono::steady_clock::now() < deadline) {
    auto t = c->next_telemetry(1s);
    down = t && t->health().has_link() && !t->health().link().connected() && !t->health().ok();
  }
  EXPECT_TRUE(down) << "no telemetry said the link is down";
  // ...then up again, by itself, and the next job succeeds.
  const auto reconnect_deadline = std::chrono::steady_clock::now() + 20s;
  v1::SubmitJobReply next;
  while (std::chrono::steady_clock::now() < reconnect_deadline) {
    next = c->submit(joint_move({90, 100, 80, 90, 90, 73}, 1.0));
    if (next.state() == v1::JOB_STATE_QUEUED) break;
    std::this_thread::sleep_for(200ms);
  }
  ASSERT_EQ(next.state(), v1::JOB_STATE_QUEUED) << "not reconnected: " << next.error().message();
  EXPECT_EQ(c->wait_job(next.job_id(), 30s).state(), v1::JOB_STATE_SUCCEEDED);
}

TEST_F(FaultGateway, LinkNoiseAtTwoPercentIsRetransmittedThroughAndTheJobSucceeds) {
  start(mega_sim_config());
  auto c = connect("noise");
  c->subscribe(50);
  v1::InjectFault noise;
  noise.set_kind(v1::FAULT_KIND_LINK_NOISE);
  noise.set_corrupt_rate(0.02);
  noise.set_drop_rate(0.0);
  ASSERT_TRUE(inject(*c, noise).has_ack());
  auto r = c->submit(joint_move({40, 120, 60, 110, 60, 40}, 0.5));
  ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
  const v1::Job j = c->wait_job(r.job_id(), 30s);
  EXPECT_EQ(j.state(), v1::JOB_STATE_SUCCEEDED) << j.error().message();
  std::optional<v1::Telemetry> t;
  for (int k = 0; k < 3; ++k) t = c->next_telemetry(1s);
  ASSERT_TRUE(t && t->health().has_link());
  const v1::LinkHealth& l = t->health().link();
  EXPECT_TRUE(l.connected());
  EXPECT_GT(l.retransmitted(), 0u) << "no block was sent again through 2 % noise";
  EXPECT_GT(l.host_bad_blocks() + l.firmware_bad_blocks(), 0u);
  ASSERT_TRUE(inject(*c, clear()).has_ack());
}

// --- The firmware in the loop (the emulator with the twin behind it) --------------------------

TEST_F(FaultGateway, WithTheFirmwareInTheLoopTheEmulatorMakesEveryFault) {
  start(mega_physics_config());
  auto c = connect("physics");
  const auto& listed = c->welcome().capabilities().injectable_faults();
  ASSERT_EQ(listed.size(), 5);
  EXPECT_EQ(listed[0], v1::FAULT_KIND_LINK_SILENCE);
  EXPECT_EQ(listed[1], v1::FAULT_KIND_LINK_NOISE);
  EXPECT_EQ(listed[2], v1::FAULT_KIND_SERVO_STALL);
  EXPECT_EQ(listed[3], v1::FAULT_KIND_OBJECT_SLIP);
  EXPECT_EQ(listed[4], v1::FAULT_KIND_CLEAR);
  v1::InjectFault slip;
  slip.set_kind(v1::FAULT_KIND_OBJECT_SLIP);
  slip.set_object("anvil");
  slip.set_friction(0.1);
  const v1::ServerMessage r = inject(*c, slip);
  ASSERT_TRUE(r.has_error()) << r.DebugString();
  EXPECT_EQ(r.error().code(), v1::INVALID_ARGUMENT);
  EXPECT_NE(r.error().message().find("ball"), std::string::npos) << r.error().message();
}

// The firmware knows nothing of the stall: it goes on pulsing its command, the twin behind it
// keeps M2 where it was, and the side channel's measured joint lags until the Supervisor's
// tracking check fails the job, as on the twin backend.
TEST_F(FaultGateway, WithTheFirmwareInTheLoopAStalledServoFailsTheJobNamingItAndTheArmHolds) {
  start(mega_physics_config());
  auto c = connect("physics-stall");
  c->subscribe(50);
  auto r = c->submit(kBallPickPlace);
  ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
  ASSERT_TRUE(wait_phase(*c, r.job_id(), "descend"));
  ASSERT_TRUE(inject(*c, stall("M2")).has_ack());
  const v1::Job j = c->wait_job(r.job_id(), 60s);
  ASSERT_EQ(j.state(), v1::JOB_STATE_FAILED) << j.DebugString();
  EXPECT_EQ(j.error().code(), v1::BACKEND_FAULT) << j.error().message();
  EXPECT_NE(j.error().message().find("M2 is not following"), std::string::npos)
      << j.error().message();
  EXPECT_NE(j.phase(), "approach") << "failed before the stall";
  // Held: the stalled M2 stays where it stopped, the others where the hold left them.
  expect_arm_holds(*c, 0.06, 1.0);

  // Cleared, the servo follows again: a move that takes M2 far from where it stalled succeeds
  // (home would not tell: it is within the check's 10 degrees of the stalled M2).
  ASSERT_TRUE(inject(*c, clear()).has_ack());
  auto next = c->submit(joint_move({30, 130, 40, 150, 20, 73}, 0.5));
  ASSERT_EQ(next.state(), v1::JOB_STATE_QUEUED) << next.error().message();
  const v1::Job h = c->wait_job(next.job_id(), 60s);
  EXPECT_EQ(h.state(), v1::JOB_STATE_SUCCEEDED) << h.error().message();
}

TEST_F(FaultGateway, WithTheFirmwareInTheLoopABallWhoseFrictionIsLoweredDuringTheCarryIsDropped) {
  start(mega_physics_config());
  std::unique_ptr<Client> c = expect_a_slip_in_the_carry_drops_the_ball("physics-slip");
  expect_arm_holds(*c, 0.06, 1.0);
  ASSERT_TRUE(inject(*c, clear()).has_ack());
}

}  // namespace
