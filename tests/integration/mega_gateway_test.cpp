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
#include <map>
#include <sstream>
#include <thread>

#include "braccio/client/client.hpp"
#include "braccio/common/build_paths.hpp"
#include "braccio/jobs/job_spec_mapping.hpp"
#include "braccio/model/servo_calibration.hpp"
#include "braccio/planning/planner.hpp"
#include "braccio/server/config.hpp"
#include "braccio/server/server.hpp"
#include "braccio_fw/pulse_width.h"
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

// A gateway config on the Mega backend, in a temporary file named after `tag` and removed with
// this: the project's arm, warnings only, and `mega` as the body of backend.mega (YAML flow
// style, e.g. "emulator: {}, shadow: false").
class MegaConfig {
 public:
  MegaConfig(const std::string& tag, const std::string& mega)
      : path_((std::filesystem::temp_directory_path() /
               ("braccio-mega-" + tag + "-" + std::to_string(getpid()) + ".yaml"))
                  .string()) {
    std::ofstream(path_) << "arm: {urdf: " << build_paths::assets().string() << "/braccio.urdf}\n"
                         << "log: {level: warn}\n"
                         << "backend: {kind: mega, mega: {" << mega << "}}\n";
    // A device is a real arm to the gateway, which then starts open only when told so: here
    // the device is an emulator's pty.
    if (mega.rfind("device:", 0) == 0)
      std::ofstream(path_, std::ios::app) << "auth: {open: true}\n";
  }
  ~MegaConfig() {
    std::error_code ignored;
    std::filesystem::remove(path_, ignored);
  }
  MegaConfig(const MegaConfig&) = delete;
  MegaConfig& operator=(const MegaConfig&) = delete;
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

// A gateway started on a MegaConfig (its file gone once the gateway has read it).
GatewayProcess mega_gateway(const std::string& tag, const std::string& mega) {
  const MegaConfig config(tag, mega);
  return GatewayProcess(build_paths::gateway(), config.path());
}

class MegaGateway : public ::testing::Test {
 protected:
  void SetUp() override {
    gateway_ = std::make_unique<GatewayProcess>(
        build_paths::gateway(), (build_paths::config_dir() / "mega-sim.yaml").string());
  }
  void TearDown() override {
    gateway_.reset();  // stopped with SIGTERM; GatewayProcess fails the test unless it exits 0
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
  // The shadow twin's cell (the default scene): predicted, never measured.
  EXPECT_EQ(w.scene_objects_size(), 2);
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
  GatewayProcess gateway = mega_gateway("lossy", "emulator: {corrupt_rate: 0.01, drop_rate: 0.01}");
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

// --- Preflight (backend.mega.preflight, on by default): every job first on a twin copy of the
// cell. mega-sim has no physics: the arm is blind, and only the dry run can tell.

TEST_F(MegaGateway, APickOfTheBall30MillimetresTooHighIsRefusedByThePreflightAndNothingMoves) {
  auto c = connect("preflight");
  EXPECT_TRUE(c->welcome().capabilities().preflight());
  c->subscribe(50);
  auto before = c->next_telemetry(2s);
  ASSERT_TRUE(before);
  std::array<double, 6> pose{};
  for (int i = 0; i < 6; ++i) pose[static_cast<std::size_t>(i)] = before->commanded_servo_deg(i);
  const auto r =
      c->submit(pick_place(point(-130, -130, 50), point(-130, 130, 20), v1::OBJECT_KIND_BALL));
  ASSERT_EQ(r.state(), v1::JOB_STATE_REJECTED);
  EXPECT_EQ(r.error().code(), v1::PREFLIGHT_FAILED) << r.error().message();
  const std::string& m = r.error().message();
  EXPECT_EQ(m.rfind("preflight on the twin: nothing grasped", 0), 0u) << m;
  EXPECT_TRUE(m.find("(phase lift, t = ") != std::string::npos ||
              m.find("(phase transfer, t = ") != std::string::npos)
      << m;
  EXPECT_EQ(c->list_jobs(true).jobs_size(), 0) << "a refused job was queued";
  // The commanded pose stays where it was, a second on.
  c->next_telemetry(0ms);
  std::optional<v1::Telemetry> t;
  const auto until = std::chrono::steady_clock::now() + 1s;
  while (std::chrono::steady_clock::now() < until) {
    t = c->next_telemetry(2s);
    ASSERT_TRUE(t);
    EXPECT_LT(max_difference(*t, pose), 0.01);
  }
  // The same pick at the ball's centre passes its dry run.
  const auto good =
      c->submit(pick_place(point(-130, -130, 20), point(-130, 130, 20), v1::OBJECT_KIND_BALL));
  EXPECT_EQ(good.state(), v1::JOB_STATE_QUEUED) << good.error().message();
}

TEST(MegaGatewayWithoutPreflight, APickOfTheBall30MillimetresTooHighIsAccepted) {
  GatewayProcess gateway = mega_gateway("no-preflight", "emulator: {}, preflight: false");
  auto c = Client::connect("127.0.0.1", gateway.port(), "no-preflight");
  EXPECT_FALSE(c->welcome().capabilities().preflight());
  const auto r =
      c->submit(pick_place(point(-130, -130, 50), point(-130, 130, 20), v1::OBJECT_KIND_BALL));
  EXPECT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
  EXPECT_EQ(gateway.stop(SIGTERM), 0);
}

TEST(MegaGatewayPreflight, TheTwinHasNoPreflightItIsTheTwin) {
  GatewayProcess gateway(build_paths::gateway(),
                         (build_paths::config_dir() / "twin-max.yaml").string());
  auto c = Client::connect("127.0.0.1", gateway.port(), "twin");
  EXPECT_EQ(c->welcome().backend(), v1::BACKEND_KIND_TWIN);
  EXPECT_FALSE(c->welcome().capabilities().preflight());
  EXPECT_EQ(gateway.stop(SIGTERM), 0);
}

// --- The shadow twin (backend.mega.shadow, on by default): on mega-sim no physics is behind the
// firmware, so a twin of the cell follows what it plays and telemetry carries its prediction.

const v1::ObjectTelemetry* object_named(const v1::Telemetry& t, const std::string& name) {
  for (const auto& o : t.objects()) {
    if (o.name() == name) return &o;
  }
  return nullptr;
}

TEST_F(MegaGateway, TheShadowTwinPredictsTheBallHeldThroughTheCarryAndPutAtThePlacePoint) {
  auto c = connect("shadow");
  const v1::Capabilities& caps = c->welcome().capabilities();
  EXPECT_TRUE(caps.predicted_object_poses());
  EXPECT_TRUE(caps.predicted_grasp_state());
  EXPECT_FALSE(caps.object_poses()) << "a prediction is not a measurement";
  EXPECT_FALSE(caps.grasp_state()) << "a prediction is not a measurement";
  EXPECT_EQ(c->welcome().scene_objects_size(), 2);  // the default scene's ball and box
  c->subscribe(50);
  const auto r =
      c->submit(pick_place(point(-130, -130, 20), point(-130, 130, 20), v1::OBJECT_KIND_BALL));
  ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
  int frames = 0;
  int transfer_frames = 0;
  int held_in_transfer = 0;
  const auto deadline = std::chrono::steady_clock::now() + 60s;
  std::optional<v1::Job> done;
  while (!done && std::chrono::steady_clock::now() < deadline) {
    const auto t = c->next_telemetry(2s);
    ASSERT_TRUE(t);
    const v1::ObjectTelemetry* ball = object_named(*t, "ball");
    ASSERT_NE(ball, nullptr);
    EXPECT_TRUE(ball->predicted());
    if (t->job_id() == r.job_id() && t->job_phase() == "transfer") {
      ++transfer_frames;
      if (ball->grasp() == v1::GRASP_STATE_HELD) ++held_in_transfer;
    }
    if (++frames % 10 == 0) {
      const v1::Job j = c->get_job(r.job_id());
      if (j.state() != v1::JOB_STATE_QUEUED && j.state() != v1::JOB_STATE_RUNNING) done = j;
    }
  }
  ASSERT_TRUE(done) << "the pick/place did not end";
  ASSERT_EQ(done->state(), v1::JOB_STATE_SUCCEEDED) << done->error().message();
  ASSERT_GT(transfer_frames, 10);
  // A frame or two of lag at the phase's ends at most.
  EXPECT_GE(held_in_transfer, transfer_frames - 3) << held_in_transfer << " of " << transfer_frames;
  // Settled: the predicted ball within 5 mm of the place point.
  std::this_thread::sleep_for(500ms);
  c->next_telemetry(0ms);
  std::optional<v1::Telemetry> t;
  for (int k = 0; k < 3; ++k) t = c->next_telemetry(2s);
  ASSERT_TRUE(t);
  const v1::ObjectTelemetry* ball = object_named(*t, "ball");
  ASSERT_NE(ball, nullptr);
  EXPECT_TRUE(ball->predicted());
  EXPECT_LT(std::hypot(ball->pose().x_mm() + 130.0, ball->pose().y_mm() - 130.0), 5.0)
      << ball->pose().x_mm() << ", " << ball->pose().y_mm();
  EXPECT_NE(ball->grasp(), v1::GRASP_STATE_HELD);
}

TEST(MegaGatewayWithoutShadow, NoObjectsAreReportedOrPredicted) {
  GatewayProcess gateway = mega_gateway("no-shadow", "emulator: {}, shadow: false");
  auto c = Client::connect("127.0.0.1", gateway.port(), "no-shadow");
  EXPECT_FALSE(c->welcome().capabilities().predicted_object_poses());
  EXPECT_FALSE(c->welcome().capabilities().predicted_grasp_state());
  EXPECT_EQ(c->welcome().scene_objects_size(), 0);
  c->subscribe(50);
  for (int k = 0; k < 5; ++k) {
    const auto t = c->next_telemetry(2s);
    ASSERT_TRUE(t);
    EXPECT_EQ(t->objects_size(), 0);
  }
  EXPECT_EQ(gateway.stop(SIGTERM), 0);
}

// braccio-mega-sim started here, not by a gateway: its firmware runs on (is never reset)
// between the gateways that open its pty, as a board without reset-on-open does.
class StandaloneEmulator {
 public:
  StandaloneEmulator() : process_({build_paths::mega_sim().string(), "--pacing", "realtime"}) {
    const std::optional<std::string> line = process_.read_line(scaled(10s));
    if (line && line->rfind("pty ", 0) == 0) pty_ = line->substr(4);
  }
  const std::string& pty() const { return pty_; }

 private:
  ChildProcess process_;
  std::string pty_;
};

std::array<double, 6> commanded(const v1::Telemetry& t) {
  std::array<double, 6> out{};
  for (int i = 0; i < 6 && i < t.commanded_servo_deg_size(); ++i) out[i] = t.commanded_servo_deg(i);
  return out;
}

// A gateway opens a pty whose firmware an earlier gateway left mid-sequence (not reset: no
// banner, and it expects whatever seq came after the last block it took): HostLink learns the
// seq from the firmware's answer to identify and the job succeeds. Two such restarts, so that
// a firmware that happens to expect seq 0 (1 in 16) cannot pass it alone.
TEST(MegaGatewayOnABoardWithoutReset, ASecondGatewayPicksUpTheFirmwaresSequence) {
  StandaloneEmulator emulator;
  ASSERT_FALSE(emulator.pty().empty()) << "braccio-mega-sim printed no pty line";
  const MegaConfig config("device", "device: " + emulator.pty());
  const std::vector<std::array<double, 6>> targets = {
      {60, 110, 70, 100, 120, 30}, {120, 80, 100, 80, 60, 60}, {90, 100, 80, 90, 90, 73}};
  std::array<double, 6> left_at{90, 90, 90, 90, 90, 73};  // the firmware's boot pose
  for (std::size_t g = 0; g < targets.size(); ++g) {
    GatewayProcess gateway(build_paths::gateway(), config.path());
    auto c = Client::connect("127.0.0.1", gateway.port(), "gateway " + std::to_string(g));
    c->subscribe(50);
    auto t = c->next_telemetry(2s);
    ASSERT_TRUE(t);
    EXPECT_TRUE(t->health().ok()) << "gateway " << g << ": " << t->health().fault();
    EXPECT_LT(max_difference(*t, left_at), 0.011)
        << "gateway " << g << " found the firmware elsewhere: was it reset?";
    auto r = c->submit(joint_move(targets[g], 1.0));
    ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED) << "gateway " << g << ": " << r.error().message();
    const v1::Job j = c->wait_job(r.job_id(), 30s);
    ASSERT_EQ(j.state(), v1::JOB_STATE_SUCCEEDED) << "gateway " << g << ": " << j.error().message();
    c->next_telemetry(0ms);
    for (int k = 0; k < 3; ++k) t = c->next_telemetry(2s);
    ASSERT_TRUE(t);
    EXPECT_LT(max_difference(*t, targets[g]), 0.011);
    left_at = commanded(*t);
    c.reset();
    ASSERT_EQ(gateway.stop(SIGTERM), 0);
  }
}

// A firmware refusal end to end. The planner never makes a setpoint this build's firmware
// refuses, so the emulator runs a test-only image whose M1 stops at 120 degrees (firmware/avr:
// braccio-firmware-test-m1-120.elf; it identifies as this build's firmware). A move the gateway
// accepts (M1 to 150, within the URDF's 180) fails BACKEND_FAULT naming the refused setpoint,
// its channel, value and limit; the arm holds where it was last played; the link's health
// counts the refusal, and the next job, within both limits, runs from the pose held.
TEST(MegaGatewayOnANarrowerFirmware, ARefusedSetpointFailsTheJobAndTheArmHolds) {
  GatewayProcess gateway = mega_gateway(
      "narrow", "emulator: {elf: " + build_paths::firmware_elf_m1_120().string() + "}");
  auto c = Client::connect("127.0.0.1", gateway.port(), "narrow");
  c->subscribe(50);
  auto t = c->next_telemetry(2s);
  ASSERT_TRUE(t);
  ASSERT_TRUE(t->health().ok()) << "the test firmware was not accepted: " << t->health().fault();

  // Slow (30 deg/s): M1 passes 120 deg a second in, after the firmware has begun to play it.
  auto r = c->submit(joint_move({150, 90, 90, 90, 90, 73}, 0.1));
  ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED)
      << "the gateway's own limits refused it: " << r.error().message();
  const v1::Job j = c->wait_job(r.job_id(), 30s);
  ASSERT_EQ(j.state(), v1::JOB_STATE_FAILED);
  EXPECT_EQ(j.error().code(), v1::BACKEND_FAULT) << j.error().message();
  const std::string& m = j.error().message();
  EXPECT_NE(m.find("the firmware refused setpoint"), std::string::npos) << m;
  EXPECT_NE(m.find("M1 12"), std::string::npos) << "the channel and value: " << m;
  EXPECT_NE(m.find("beyond its limit 120.00 deg"), std::string::npos) << "the limit: " << m;

  // Held: the firmware's pose no longer changes, short of the limit.
  std::this_thread::sleep_for(300ms);
  c->next_telemetry(0ms);
  auto held = c->next_telemetry(2s);
  ASSERT_TRUE(held);
  const std::array<double, 6> pose = commanded(*held);
  EXPECT_LE(pose[0], 120.0);
  EXPECT_GT(pose[0], 95.0) << "the move had not begun";
  bool refusal_counted = false;
  for (int k = 0; k < 75; ++k) {  // 1.5 s: the firmware's counters come once a second
    auto next = c->next_telemetry(1s);
    ASSERT_TRUE(next);
    ASSERT_LT(max_difference(*next, pose), 1e-9) << "the arm moved after the refusal";
    EXPECT_TRUE(next->health().ok()) << "a refusal is not a link fault: " << next->health().fault();
    refusal_counted = refusal_counted || next->health().link().refused_setpoints() > 0;
  }
  EXPECT_TRUE(refusal_counted) << "the link's health does not count the refusal";

  auto again = c->submit(joint_move({100, 100, 80, 90, 90, 73}, 1.0));
  ASSERT_EQ(again.state(), v1::JOB_STATE_QUEUED) << again.error().message();
  const v1::Job ok = c->wait_job(again.job_id(), 30s);
  EXPECT_EQ(ok.state(), v1::JOB_STATE_SUCCEEDED) << ok.error().message();
  EXPECT_EQ(gateway.stop(SIGTERM), 0);
}

// The arm's calibration reaches the firmware at connect (set_calibration, its hash checked): a
// calibrated arm is driven, and one the firmware will not take is not.
class CalibratedMegaConfig {
 public:
  /// `urdf_max_offset_deg`: the gateway's URDF's bound (the firmware's is the project's 20).
  CalibratedMegaConfig(const std::string& tag, const std::string& offsets,
                       double urdf_max_offset_deg = 20.0)
      : dir_(std::filesystem::temp_directory_path() /
             ("braccio-calibrated-" + tag + "-" + std::to_string(getpid()))) {
    std::filesystem::create_directories(dir_);
    std::ifstream in(build_paths::urdf());
    std::stringstream urdf;
    urdf << in.rdbuf();
    std::string text = urdf.str();
    const std::string bound = "max_servo_offset_deg=\"20\"";
    text.replace(text.find(bound), bound.size(),
                 "max_servo_offset_deg=\"" + std::to_string(urdf_max_offset_deg) + "\"");
    std::ofstream(dir_ / "braccio.urdf") << text;
    std::ofstream(dir_ / "gateway.yaml")
        << "arm: {urdf: braccio.urdf, calibration: {servo_offsets_deg: {" << offsets << "}}}\n"
        << "log: {level: warn}\n"
        << "backend: {kind: mega, mega: {emulator: {}}}\n";
  }
  ~CalibratedMegaConfig() {
    std::error_code ignored;
    std::filesystem::remove_all(dir_, ignored);
  }
  std::string path() const { return (dir_ / "gateway.yaml").string(); }

 private:
  std::filesystem::path dir_;
};

TEST(MegaGatewayCalibration, ACalibratedArmIsDrivenWithTheFirmwareJudgingByItsOffsets) {
  const CalibratedMegaConfig config("driven", "M2: -3.25, M3: 4, M6: 1.5");
  GatewayProcess gateway(build_paths::gateway(), config.path());
  auto c = Client::connect("127.0.0.1", gateway.port(), "calibrated");
  const auto& joints = c->welcome().limits().joints();
  ASSERT_EQ(joints.size(), 6);
  EXPECT_DOUBLE_EQ(joints[1].servo_offset_deg(), -3.25);
  EXPECT_DOUBLE_EQ(joints[2].servo_offset_deg(), 4.0);
  EXPECT_DOUBLE_EQ(joints[0].servo_offset_deg(), 0.0);
  EXPECT_DOUBLE_EQ(joints[1].min_servo_deg(), 15.0) << "the servo's range, whatever the offset";
  // Home is every joint at 0: on this arm, its servos' own zeros.
  EXPECT_DOUBLE_EQ(joints[1].home_servo_deg(), 86.75);
  c->subscribe(50);
  auto t = c->next_telemetry(2s);
  ASSERT_TRUE(t);
  ASSERT_TRUE(t->health().ok()) << t->health().fault();
  auto r = c->submit(home());
  ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
  const v1::Job j = c->wait_job(r.job_id(), 30s);
  ASSERT_EQ(j.state(), v1::JOB_STATE_SUCCEEDED) << j.error().message();
  std::this_thread::sleep_for(200ms);
  c->next_telemetry(0ms);
  auto at_home = c->next_telemetry(2s);
  ASSERT_TRUE(at_home);
  EXPECT_LT(max_difference(*at_home, {90, 86.75, 94, 90, 90, 73}), 0.01)
      << "the gripper's 0 (servo 74.5) is past its servo's 73: home closes it to 73";
  EXPECT_EQ(gateway.stop(SIGTERM), 0);
}

TEST(MegaGatewayCalibration, AFirmwareThatRefusesTheArmsCalibrationIsNotDriven) {
  // The gateway's URDF allows 30 degrees; the firmware was built from the project's (20).
  const CalibratedMegaConfig config("refused", "M3: 25", 30.0);
  GatewayProcess gateway(build_paths::gateway(), config.path());
  auto c = Client::connect("127.0.0.1", gateway.port(), "refused");
  c->subscribe(50);
  auto t = c->next_telemetry(2s);
  ASSERT_TRUE(t);
  EXPECT_FALSE(t->health().ok());
  const std::string& fault = t->health().fault();
  EXPECT_NE(fault.find("refused the firmware"), std::string::npos) << fault;
  EXPECT_NE(fault.find("the firmware refused the arm's calibration: an offset is past its "
                       "max_servo_offset_deg"),
            std::string::npos)
      << fault;
  auto r = c->submit(home());
  std::string why = r.error().message();
  if (r.state() == v1::JOB_STATE_QUEUED) {
    const v1::Job j = c->wait_job(r.job_id(), 30s);
    EXPECT_NE(j.state(), v1::JOB_STATE_SUCCEEDED) << "a firmware without the calibration moved";
    why = j.error().message();
  }
  EXPECT_NE(why.find("calibration"), std::string::npos) << why;
  EXPECT_EQ(gateway.stop(SIGTERM), 0);
}

namespace pulses {

using braccio::fw::kPulseMaxUs;
using braccio::fw::kPulseMinUs;

// The Servo library's mapping the firmware makes pulses with (pulse_width.h), unquantised.
double width_us(double servo_deg) {
  return kPulseMinUs + servo_deg * (kPulseMaxUs - kPulseMinUs) / 180.0;
}

using Frame = std::array<double, 6>;  // M1..M6 pulse widths, us

// The pulses braccio-mega-sim --record wrote (time_s,pin,width_us), one Frame per 20 ms servo
// frame in order. The six pulses of a frame rise within a fraction of a millisecond of each
// other, so each is put in the frame nearest its rise counted from M1's first. A frame inside
// the recording without exactly one pulse per servo fails the test.
std::vector<Frame> recorded_frames(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  EXPECT_TRUE(std::getline(in, line)) << "no recording at " << path;
  EXPECT_EQ(line, "time_s,pin,width_us");
  std::array<std::vector<std::pair<double, double>>, 6> by_channel;
  while (std::getline(in, line)) {
    std::stringstream row(line);
    std::string time, pin, width;
    std::getline(row, time, ',');
    std::getline(row, pin, ',');
    std::getline(row, width, ',');
    if (pin.size() != 2 || pin[0] != 'M' || pin[1] < '1' || pin[1] > '6') continue;  // pin 12
    by_channel[static_cast<std::size_t>(pin[1] - '1')].emplace_back(std::stod(time),
                                                                    std::stod(width));
  }
  if (by_channel[0].empty()) {
    ADD_FAILURE() << "no M1 pulses recorded in " << path;
    return {};
  }
  const double t0 = by_channel[0].front().first;
  std::map<long, Frame> frames;
  std::map<long, int> pulses_in;
  for (std::size_t c = 0; c < 6; ++c) {
    for (const auto& [t, w] : by_channel[c]) {
      const long k = std::lround((t - t0) / 0.020);
      frames[k][c] = w;
      pulses_in[k] |= 1 << c;
      EXPECT_LT(std::abs(t - t0 - 0.020 * static_cast<double>(k)), 0.002)
          << "M" << c + 1 << " pulse at " << t << " s is not on the 20 ms frame";
    }
  }
  std::vector<Frame> out;
  const long first = frames.begin()->first, last = frames.rbegin()->first;
  for (long k = first; k <= last; ++k) {
    const bool whole = pulses_in.count(k) && pulses_in[k] == 0x3f;
    if (!whole && k != first && k != last) {  // the recording may cut its first and last frame
      ADD_FAILURE() << "frame " << k << " lacks a pulse (servo mask " << pulses_in[k] << ")";
    }
    if (whole) out.push_back(frames[k]);
  }
  return out;
}

// The largest difference, in us, of a recorded frame from a setpoint (servo degrees).
double error_us(const Frame& recorded, const model::ServoDegrees& setpoint) {
  double worst = 0.0;
  for (std::size_t c = 0; c < 6; ++c)
    worst = std::max(worst, std::abs(recorded[c] - width_us(setpoint[c])));
  return worst;
}

struct Placement {
  std::size_t offset = 0;       // recorded frame of the plan's first setpoint
  double worst_us = 1e9;        // over every setpoint of the plan
  std::size_t worst_frame = 0;  // the plan's frame where it was worst
};

// Where the plan sits in the recording, from `from` on: the offset at which its setpoints, one
// per recorded frame, fit best (a plan's motion pins it to one frame: its frames differ by up
// to 60 us at full speed).
Placement place(const std::vector<Frame>& recorded, std::size_t from,
                const std::vector<model::ServoDegrees>& plan) {
  Placement best;
  for (std::size_t o = from; o + plan.size() <= recorded.size(); ++o) {
    Placement p{o, 0.0, 0};
    for (std::size_t k = 0; k < plan.size() && p.worst_us < best.worst_us; ++k) {
      const double e = error_us(recorded[o + k], plan[k]);
      if (e > p.worst_us) p = {o, e, k};
    }
    if (p.worst_us < best.worst_us) best = p;
  }
  return best;
}

}  // namespace pulses

// The test the issue asks for: through the gateway (TCP API -> planner -> MegaBackend -> the
// firmware in simavr), the pulses the emulator records are the job's planned setpoints, frame
// by frame: every setpoint of each plan on consecutive 20 ms frames within 1 us of the Servo
// library's width for it (0.05 degree is one 0.5 us tick), none missing, none extra, in order,
// and the pose held before, between and after the jobs. The plans are made here by the same
// planner from the same config and start pose (deterministic), as the gateway made them.
TEST(MegaGatewayPulses, TheRecordedPulsesAreThePlannedSetpointsFrameByFrame) {
  const std::string record = (std::filesystem::temp_directory_path() /
                              ("braccio-mega-pulses-" + std::to_string(getpid()) + ".csv"))
                                 .string();
  const MegaConfig config_file("pulses", "emulator: {record: " + record + "}");
  const gateway::Config config = gateway::load_config(config_file.path());
  const model::ArmModel arm = model::ArmModel::load(config.arm.urdf);

  auto gateway_process =
      std::make_unique<GatewayProcess>(build_paths::gateway(), config_file.path());
  auto c = Client::connect("127.0.0.1", gateway_process->port(), "pulses");
  const gateway::Planner planner(
      arm, gateway::planner_options(config.limits, c->welcome().limits().servo_frame_s()));

  const std::vector<v1::JobSpec> jobs = {
      joint_move({60, 110, 70, 100, 120, 30}, 1.0),
      pick_place(point(-130, -130, 20), point(-130, 130, 20), v1::OBJECT_KIND_BALL)};
  std::vector<std::vector<model::ServoDegrees>> plans;
  model::ServoDegrees start = model::joints_to_servo(arm, arm.home());  // the firmware boots there
  const model::ServoDegrees boot_pose = start;
  for (const v1::JobSpec& spec : jobs) {
    auto request = gateway::to_motion_request(spec);
    ASSERT_TRUE(request) << request.error().message();
    auto plan = planner.plan(*request, start);
    ASSERT_TRUE(plan) << plan.error().message;
    auto r = c->submit(spec);
    ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
    const v1::Job j = c->wait_job(r.job_id(), 60s);
    ASSERT_EQ(j.state(), v1::JOB_STATE_SUCCEEDED) << j.error().message();
    ASSERT_NEAR(j.planned_duration_s(), plan->duration_s(), 1e-9)
        << "the gateway planned another motion than this test";
    plans.push_back(plan->frames);
    start = plan->frames.back();
  }
  std::this_thread::sleep_for(300ms);            // some frames of the last pose held
  ASSERT_EQ(gateway_process->stop(SIGTERM), 0);  // the emulator ends with it: its CSV is whole

  const std::vector<pulses::Frame> recorded = pulses::recorded_frames(record);
  std::filesystem::remove(record);
  ASSERT_GT(recorded.size(), 100u);
  std::size_t cursor = 0, compared = 0;
  double worst_us = 0.0;
  model::ServoDegrees held = boot_pose;
  for (std::size_t j = 0; j < plans.size(); ++j) {
    const pulses::Placement p = pulses::place(recorded, cursor, plans[j]);
    ASSERT_LE(p.worst_us, 1.0) << "job " << j << ": no placement of its " << plans[j].size()
                               << " setpoints fits the recorded pulses; at best frame "
                               << p.worst_frame << " is " << p.worst_us << " us off (a setpoint "
                               << "missing, repeated or out of order)";
    // Before it, from the end of the last job: only the pose held, nothing else played.
    for (std::size_t k = cursor; k < p.offset; ++k) {
      ASSERT_LE(pulses::error_us(recorded[k], held), 1.0)
          << "recorded frame " << k << " before job " << j << " is not the pose held";
    }
    worst_us = std::max(worst_us, p.worst_us);
    compared += plans[j].size();
    cursor = p.offset + plans[j].size();
    held = plans[j].back();
  }
  ASSERT_LT(cursor, recorded.size()) << "the recording ends inside the last job";
  for (std::size_t k = cursor; k < recorded.size(); ++k) {
    ASSERT_LE(pulses::error_us(recorded[k], held), 1.0)
        << "recorded frame " << k << " after the last job: something extra was played";
  }
  std::printf(
      "%zu planned setpoints matched %zu recorded frames one to one, worst %.3f us "
      "(%.3f servo deg)\n",
      compared, recorded.size(), worst_us, worst_us * 180.0 / (fw::kPulseMaxUs - fw::kPulseMinUs));
}

}  // namespace
