// The gateway on the Mega backend, against the firmware ELF in simavr: a real braccio-gateway
// process started with assets/config/mega-sim.yaml (it starts braccio-mega-sim as its child
// and opens its pty), spoken to over TCP only. What the generic suite cannot say about a
// serial arm: the Welcome of a backend that measures nothing, a joint move and a pick/place to
// SUCCEEDED on the firmware's frame clock, an e-stop the firmware holds, and a lost link that
// fails the running job with the reason and heals by itself.

#include <dirent.h>
#include <gtest/gtest.h>
#include <signal.h>

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include "braccio/client/client.hpp"
#include "gateway_process.hpp"
#include "test_support.hpp"

using namespace braccio;
using namespace braccio::testing;
using namespace std::chrono_literals;

namespace {

double max_difference(const v1::Telemetry& t, const std::array<double, 6>& servo_deg) {
  double worst = 0.0;
  for (int i = 0; i < 6 && i < t.commanded_servo_deg_size(); ++i)
    worst = std::max(worst, std::abs(t.commanded_servo_deg(i) - servo_deg[i]));
  return worst;
}

/// The gateway's child processes (the emulator), from /proc/PID/task/*/children.
std::vector<pid_t> children_of(pid_t pid) {
  std::vector<pid_t> out;
  const std::string tasks = "/proc/" + std::to_string(pid) + "/task";
  DIR* dir = opendir(tasks.c_str());
  if (!dir) return out;
  while (dirent* e = readdir(dir)) {
    if (e->d_name[0] == '.') continue;
    std::ifstream in(tasks + "/" + e->d_name + "/children");
    for (pid_t child = 0; in >> child;) out.push_back(child);
  }
  closedir(dir);
  return out;
}

class MegaGateway : public ::testing::Test {
 protected:
  void SetUp() override {
    gateway_ = std::make_unique<GatewayProcess>(BRACCIO_GATEWAY_EXE, BRACCIO_MEGA_SIM_CONFIG);
  }
  void TearDown() override {
    if (gateway_ && gateway_->alive()) {
      EXPECT_EQ(gateway_->stop(SIGTERM), 0) << "the gateway did not exit cleanly";
    }
  }
  std::unique_ptr<Client> connect(const std::string& name) {
    return Client::connect("127.0.0.1", gateway_->port(), name);
  }
  std::unique_ptr<GatewayProcess> gateway_;
};

TEST_F(MegaGateway, WelcomeSaysItIsTheMegaAndMeasuresNothing) {
  auto c = connect("info");
  const v1::Welcome& w = c->welcome();
  EXPECT_EQ(w.backend(), v1::BACKEND_KIND_MEGA);
  EXPECT_NE(w.backend_description().find("simavr"), std::string::npos) << w.backend_description();
  EXPECT_FALSE(w.capabilities().measured_joints());
  EXPECT_FALSE(w.capabilities().object_poses());
  EXPECT_FALSE(w.capabilities().grasp_state());
  EXPECT_FALSE(w.capabilities().gripper_pose());
  EXPECT_DOUBLE_EQ(w.limits().servo_frame_s(), 0.020);
  EXPECT_EQ(w.scene_objects_size(), 0);
  // Connected and identified before it listened: healthy, with the firmware's home pose.
  c->subscribe(50);
  auto t = c->next_telemetry(2s);
  ASSERT_TRUE(t);
  EXPECT_TRUE(t->health().ok()) << t->health().fault();
  EXPECT_LT(max_difference(*t, {90, 90, 90, 90, 90, 73}), 0.01);
}

TEST_F(MegaGateway, AJointMoveSucceedsAndTheFirmwareEndsAtItsTarget) {
  auto c = connect("move");
  c->subscribe(50);
  const std::array<double, 6> target{60, 110, 70, 100, 120, 30};
  auto r = c->submit(joint_move(target, 1.0));
  ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
  const auto started = std::chrono::steady_clock::now();
  const v1::Job j = c->wait_job(r.job_id(), 30s);
  const double wall_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  ASSERT_EQ(j.state(), v1::JOB_STATE_SUCCEEDED) << j.error().message();
  // The firmware's own commanded pose (from its status), to its 0.01 degree, in a frame made
  // after the job ended (the client may still hold older ones).
  c->next_telemetry(0ms);
  std::optional<v1::Telemetry> t;
  for (int k = 0; k < 3; ++k) t = c->next_telemetry(2s);
  ASSERT_TRUE(t);
  EXPECT_LT(max_difference(*t, target), 0.011);
  EXPECT_TRUE(t->health().ok()) << t->health().fault();
  // Played on the firmware's 20 ms frames: no faster than planned, and at most the streaming
  // lead (0.5 s) and a little more later.
  EXPECT_GE(wall_s, j.planned_duration_s() - 0.05);
  EXPECT_LE(wall_s, j.planned_duration_s() + 1.0);
}

TEST_F(MegaGateway, APickAndPlaceRunsEveryPhaseToSucceeded) {
  auto c = connect("pick");
  auto r = c->submit(pick_place(point(-130, -130, 20), point(-130, 130, 20), v1::OBJECT_KIND_BALL));
  ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
  const v1::Job j = c->wait_job(r.job_id(), 60s);
  ASSERT_EQ(j.state(), v1::JOB_STATE_SUCCEEDED) << j.error().message();
  std::vector<std::string> phases;
  for (const auto& e : c->job_events()) {
    if (e.job().job_id() == r.job_id() && e.job().state() == v1::JOB_STATE_RUNNING)
      phases.push_back(e.job().phase());
  }
  const std::vector<std::string> expected{"approach", "descend", "close", "lift",
                                          "transfer", "descend", "open",  "retreat"};
  EXPECT_EQ(phases, expected);
}

TEST_F(MegaGateway, AnEStopHoldsTheFirmwaresPoseUntilReset) {
  auto c = connect("estop");
  c->subscribe(50);
  auto r = c->submit(joint_move({20, 90, 90, 90, 90, 73}, 0.1));
  ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
  // Moving: the commanded pose has left home.
  ASSERT_TRUE(c->next_telemetry(2s));
  const auto deadline = std::chrono::steady_clock::now() + 5s;
  std::optional<v1::Telemetry> moving;
  while (std::chrono::steady_clock::now() < deadline) {
    moving = c->next_telemetry(1s);
    if (moving && max_difference(*moving, {90, 90, 90, 90, 90, 73}) > 5.0) break;
  }
  ASSERT_TRUE(moving);
  c->estop("test");
  const v1::Job j = c->wait_job(r.job_id(), 5s);
  EXPECT_EQ(j.state(), v1::JOB_STATE_FAILED);
  EXPECT_EQ(j.error().code(), v1::ESTOPPED) << j.error().message();
  // Within the streaming lead the firmware has flushed its queue; from then on the pose stays.
  std::this_thread::sleep_for(600ms);
  c->next_telemetry(0ms);
  auto held = c->next_telemetry(2s);
  ASSERT_TRUE(held);
  std::array<double, 6> pose{};
  for (int i = 0; i < 6; ++i) pose[i] = held->commanded_servo_deg(i);
  EXPECT_GT(max_difference(*held, {20, 90, 90, 90, 90, 73}), 5.0) << "the move was not stopped";
  // Held near where the e-stop found it: the firmware's queue (up to 0.5 s of the move, 15 deg
  // here) was flushed, not played out.
  std::array<double, 6> at_estop{};
  for (int i = 0; i < 6; ++i) at_estop[i] = moving->commanded_servo_deg(i);
  EXPECT_LT(max_difference(*held, at_estop), 3.0) << "the firmware played its queue out";
  for (int k = 0; k < 50; ++k) {
    auto t = c->next_telemetry(1s);
    ASSERT_TRUE(t);
    ASSERT_LT(max_difference(*t, pose), 1e-9) << "the arm moved after the e-stop";
    EXPECT_TRUE(t->health().ok()) << "a hold is not a fault: " << t->health().fault();
  }
  auto refused = c->submit(joint_move({90, 90, 90, 90, 90, 73}));
  EXPECT_EQ(refused.state(), v1::JOB_STATE_REJECTED);
  c->reset_estop();
  auto again = c->submit(joint_move({90, 90, 90, 90, 90, 73}, 1.0));
  ASSERT_EQ(again.state(), v1::JOB_STATE_QUEUED) << again.error().message();
  EXPECT_EQ(c->wait_job(again.job_id(), 30s).state(), v1::JOB_STATE_SUCCEEDED);
}

TEST_F(MegaGateway, ALostLinkFailsTheJobWithTheReasonAndTheBackendReconnects) {
  auto c = connect("link");
  const std::vector<pid_t> emulators = children_of(gateway_->pid());
  ASSERT_EQ(emulators.size(), 1u) << "expected the gateway to run one emulator";
  auto r = c->submit(joint_move({20, 90, 90, 90, 90, 73}, 0.1));
  ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
  std::this_thread::sleep_for(800ms);
  // The emulator stops answering, as a board whose cable is pulled.
  ASSERT_EQ(kill(emulators[0], SIGSTOP), 0);
  const auto lost_at = std::chrono::steady_clock::now();
  const v1::Job j = c->wait_job(r.job_id(), 5s);
  const double detect_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - lost_at).count();
  kill(emulators[0], SIGCONT);  // the backend has given up on it: it will be ended
  EXPECT_EQ(j.state(), v1::JOB_STATE_FAILED);
  EXPECT_EQ(j.error().code(), v1::BACKEND_FAULT) << j.error().message();
  EXPECT_NE(j.error().message().find("link"), std::string::npos) << j.error().message();
  EXPECT_NE(j.error().message().find("lost"), std::string::npos) << j.error().message();
  EXPECT_LT(detect_s, 1.5) << "the lost link was noticed late";
  // It reconnects by itself (a fresh emulator, booted as a board is on open) and runs jobs.
  const auto deadline = std::chrono::steady_clock::now() + 15s;
  v1::SubmitJobReply next;
  while (std::chrono::steady_clock::now() < deadline) {
    next = c->submit(joint_move({90, 100, 80, 90, 90, 73}, 1.0));
    if (next.state() == v1::JOB_STATE_QUEUED) break;
    EXPECT_EQ(next.error().code(), v1::BACKEND_FAULT) << next.error().message();
    std::this_thread::sleep_for(200ms);
  }
  ASSERT_EQ(next.state(), v1::JOB_STATE_QUEUED) << "not reconnected: " << next.error().message();
  EXPECT_EQ(c->wait_job(next.job_id(), 30s).state(), v1::JOB_STATE_SUCCEEDED);
  const std::vector<pid_t> now_running = children_of(gateway_->pid());
  ASSERT_EQ(now_running.size(), 1u);
  EXPECT_NE(now_running[0], emulators[0]) << "the stopped emulator is still the gateway's";
}

// The link's health reaches every subscriber (BackendHealth.link): up, with a measured round
// trip and the stream's lead while a job runs; down, with the fault, once the firmware is silent.
TEST_F(MegaGateway, SubscribersSeeTheLinksHealthAndItsLoss) {
  auto c = connect("health");
  c->subscribe(50);
  auto first = c->next_telemetry(2s);
  ASSERT_TRUE(first);
  ASSERT_TRUE(first->health().has_link()) << "no link health in the Mega's telemetry";
  auto r = c->submit(joint_move({40, 120, 60, 110, 60, 40}, 0.5));
  ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
  std::uint32_t most_ahead = 0;
  double round_trip_ms = 0.0;
  bool seen_running = false;
  const auto job_deadline = std::chrono::steady_clock::now() + 10s;
  while (std::chrono::steady_clock::now() < job_deadline) {
    auto t = c->next_telemetry(1s);
    if (!t) continue;
    ASSERT_TRUE(t->health().has_link());
    const v1::LinkHealth& l = t->health().link();
    EXPECT_TRUE(l.connected());
    round_trip_ms = l.round_trip_ms();
    if (t->job_id() == r.job_id()) {
      seen_running = true;
      most_ahead = std::max(most_ahead, l.setpoints_ahead());
    } else if (seen_running) {
      break;  // the job has ended
    }
  }
  EXPECT_TRUE(seen_running);
  EXPECT_EQ(c->wait_job(r.job_id(), 10s).state(), v1::JOB_STATE_SUCCEEDED);
  EXPECT_GT(round_trip_ms, 0.0);
  EXPECT_LT(round_trip_ms, 100.0) << "a round trip this long means retransmissions";
  EXPECT_GT(most_ahead, 0u) << "the stream never ran ahead of the firmware";
  EXPECT_LE(most_ahead, 32u) << "more ahead than the firmware's queue holds";

  const std::vector<pid_t> emulators = children_of(gateway_->pid());
  ASSERT_EQ(emulators.size(), 1u);
  ASSERT_EQ(kill(emulators[0], SIGSTOP), 0);
  std::optional<v1::Telemetry> lost;
  const auto deadline = std::chrono::steady_clock::now() + 3s;
  while (std::chrono::steady_clock::now() < deadline) {
    auto t = c->next_telemetry(1s);
    if (t && t->health().has_link() && !t->health().link().connected()) {
      lost = t;
      break;
    }
  }
  kill(emulators[0], SIGCONT);
  ASSERT_TRUE(lost) << "no subscriber was told the link is down";
  EXPECT_FALSE(lost->health().ok());
  EXPECT_NE(lost->health().fault().find("lost"), std::string::npos) << lost->health().fault();
  EXPECT_GE(lost->health().link().reconnects(), 1u);
  // And up again once the backend has reconnected by itself.
  bool up_again = false;
  const auto reconnect_deadline = std::chrono::steady_clock::now() + 15s;
  while (!up_again && std::chrono::steady_clock::now() < reconnect_deadline) {
    auto t = c->next_telemetry(1s);
    up_again = t && t->health().ok() && t->health().link().connected();
  }
  EXPECT_TRUE(up_again) << "the link never came back";
}

TEST_F(MegaGateway, TheEmulatorEndsWithTheGateway) {
  const std::vector<pid_t> emulators = children_of(gateway_->pid());
  ASSERT_EQ(emulators.size(), 1u);
  ASSERT_EQ(gateway_->stop(SIGTERM), 0);
  std::this_thread::sleep_for(200ms);
  EXPECT_NE(kill(emulators[0], 0), 0) << "the emulator outlived the gateway";
}

// 1 % of the link's bytes corrupted and 1 % dropped, each way (the emulator's faults): every
// job either plays all its setpoints or fails naming the link or the firmware, never something
// else, and the gateway stays up and healthy.
TEST(MegaGatewayOnALossyLink, EveryJobSucceedsOrFailsWithALinkReason) {
  const std::string config = (std::filesystem::temp_directory_path() /
                              ("braccio-mega-lossy-" + std::to_string(getpid()) + ".yaml"))
                                 .string();
  std::ofstream(config) << "arm: {urdf: " << BRACCIO_ASSETS_DIR << "/braccio.urdf}\n"
                        << "log: {level: warn}\n"
                        << "backend: {kind: mega, mega: {emulator: {corrupt_rate: 0.01, "
                           "drop_rate: 0.01}}}\n";
  GatewayProcess gateway(BRACCIO_GATEWAY_EXE, config);
  std::filesystem::remove(config);
  auto c = Client::connect("127.0.0.1", gateway.port(), "lossy");
  int succeeded = 0;
  const std::vector<v1::JobSpec> jobs = {
      pick_place(point(-130, -130, 20), point(-130, 130, 20), v1::OBJECT_KIND_BALL),
      joint_move({60, 110, 70, 100, 120, 30}, 0.5), home(0.5)};
  for (const v1::JobSpec& spec : jobs) {
    v1::SubmitJobReply r;
    for (int attempt = 0; attempt < 50; ++attempt) {  // after a lost link, until reconnected
      r = c->submit(spec);
      if (r.state() == v1::JOB_STATE_QUEUED) break;
      ASSERT_EQ(r.error().code(), v1::BACKEND_FAULT) << r.error().message();
      std::this_thread::sleep_for(200ms);
    }
    ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
    const v1::Job j = c->wait_job(r.job_id(), 60s);
    if (j.state() == v1::JOB_STATE_SUCCEEDED) {
      ++succeeded;
      continue;
    }
    ASSERT_EQ(j.state(), v1::JOB_STATE_FAILED);
    EXPECT_EQ(j.error().code(), v1::BACKEND_FAULT) << j.error().message();
    const std::string& m = j.error().message();
    EXPECT_TRUE(m.find("link") != std::string::npos || m.find("firmware") != std::string::npos)
        << m;
  }
  // The firmware under simavr plays every setpoint at these rates (tests/firmware); a job lost
  // to them here would be the backend's doing.
  EXPECT_EQ(succeeded, 3);
  EXPECT_EQ(gateway.stop(SIGTERM), 0);
}

}  // namespace
