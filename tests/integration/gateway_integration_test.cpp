// The gateway as users see it: a real braccio-gateway process (started per test on an
// ephemeral port) spoken to over TCP only, through braccio::Client or a raw socket.
// Parametrised by the gateway's config so that the same suite runs against every backend:
// set BRACCIO_INTEGRATION_CONFIGS to a colon-separated list of configs (default: the twin at
// speed max). Checks that need what a backend cannot measure are skipped on it.

#include <gtest/gtest.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <unistd.h>
#include <yaml-cpp/yaml.h>

#include <array>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <set>
#include <sstream>
#include <thread>

#include "braccio/client/client.hpp"
#include "braccio/planning/spline.hpp"
#include "gateway_process.hpp"
#include "test_support.hpp"

using namespace braccio;
using namespace braccio::testing;
using namespace std::chrono_literals;

namespace {

std::vector<std::string> configs() {
  const char* env = std::getenv("BRACCIO_INTEGRATION_CONFIGS");
  std::string list = env && *env ? env : BRACCIO_TEST_CONFIG;
  std::vector<std::string> out;
  std::stringstream ss(list);
  for (std::string item; std::getline(ss, item, ':');) {
    if (!item.empty()) out.push_back(item);
  }
  return out;
}

const v1::ObjectTelemetry* object(const v1::Telemetry& t, const std::string& name) {
  for (const auto& o : t.objects()) {
    if (o.name() == name) return &o;
  }
  return nullptr;
}

// A telemetry frame produced after this call (the client keeps the latest one it has read).
std::optional<v1::Telemetry> fresh_telemetry(Client& c) {
  c.next_telemetry(std::chrono::milliseconds(0));
  return c.next_telemetry(std::chrono::seconds(2));
}

class Gateway : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    gateway_ = std::make_unique<GatewayProcess>(BRACCIO_GATEWAY_EXE, GetParam());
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

TEST_P(Gateway, WelcomeDescribesTheBackend) {
  auto c = connect("info");
  const v1::Welcome& w = c->welcome();
  EXPECT_EQ(w.protocol_version(), 1u);
  EXPECT_NE(w.backend(), v1::BACKEND_KIND_UNSPECIFIED);
  ASSERT_EQ(w.limits().joints_size(), 6);
  EXPECT_EQ(w.limits().joints(0).channel(), "M1");
  EXPECT_GT(w.limits().joints(1).max_speed_deg_s(), 0.0);
  EXPECT_NEAR(w.workspace().radius_mm(), 400.0, 1e-6);
  EXPECT_GT(c->ping("x").server_time_ns(), 0u);
}

TEST_P(Gateway, PickPlaceOfTheBallAndTheBoxEndWherePlaced) {
  auto c = connect("pick-place");
  c->subscribe(20);
  auto ball =
      c->submit(pick_place(point(-130, -130, 20), point(-130, 130, 20), v1::OBJECT_KIND_BALL));
  ASSERT_EQ(ball.state(), v1::JOB_STATE_QUEUED) << ball.error().message();
  auto box = c->submit(pick_place(point(160, -200, 20), point(200, 160, 20), v1::OBJECT_KIND_BOX));
  ASSERT_EQ(box.state(), v1::JOB_STATE_QUEUED) << box.error().message();
  const v1::Job b1 = c->wait_job(ball.job_id(), 120s);
  EXPECT_EQ(b1.state(), v1::JOB_STATE_SUCCEEDED) << b1.error().message();
  const v1::Job b2 = c->wait_job(box.job_id(), 120s);
  EXPECT_EQ(b2.state(), v1::JOB_STATE_SUCCEEDED) << b2.error().message();
  // Every phase was announced, in order.
  std::vector<std::string> phases;
  for (const auto& e : c->job_events()) {
    if (e.job().job_id() == ball.job_id() && e.job().state() == v1::JOB_STATE_RUNNING)
      phases.push_back(e.job().phase());
  }
  const std::vector<std::string> expected{"approach", "descend", "close", "lift",
                                          "transfer", "descend", "open",  "retreat"};
  EXPECT_EQ(phases, expected);
  if (!c->welcome().capabilities().object_poses())
    GTEST_SKIP() << "the backend cannot see the objects";
  std::this_thread::sleep_for(300ms);
  auto t = fresh_telemetry(*c);
  ASSERT_TRUE(t);
  const auto* ob = object(*t, "ball");
  const auto* ox = object(*t, "box");
  ASSERT_TRUE(ob && ox);
  // Within 5 mm of the place point, resting on the table (the box level: it keeps the
  // attitude it was picked up with, so the job has no warning).
  EXPECT_NEAR(ob->pose().x_mm(), -130.0, 5.0);
  EXPECT_NEAR(ob->pose().y_mm(), 130.0, 5.0);
  EXPECT_NEAR(ob->pose().z_mm(), 20.0, 1.0);
  EXPECT_NEAR(ox->pose().x_mm(), 200.0, 5.0);
  EXPECT_NEAR(ox->pose().y_mm(), 160.0, 5.0);
  EXPECT_NEAR(ox->pose().z_mm(), 15.0, 1.0);
  EXPECT_EQ(b2.warnings_size(), 0) << b2.warnings(0);
}

TEST_P(Gateway, APickThatGraspsNothingFailsAndSaysSo) {
  auto c = connect("empty-pick");
  if (!c->welcome().capabilities().grasp_state()) GTEST_SKIP() << "the backend cannot tell a grasp";
  auto r = c->submit(pick_place(point(150, 100, 20), point(150, -100, 20), v1::OBJECT_KIND_BALL));
  ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
  const v1::Job j = c->wait_job(r.job_id(), 60s);
  EXPECT_EQ(j.state(), v1::JOB_STATE_FAILED);
  EXPECT_EQ(j.error().code(), v1::GRASP_FAILED) << j.error().message();
  EXPECT_NE(j.error().message().find("nothing grasped"), std::string::npos) << j.error().message();
}

TEST_P(Gateway, ACartesianTrajectoryIsTrackedWithinTwoMillimetres) {
  auto c = connect("trajectory");
  c->subscribe(100);
  const std::vector<Eigen::Vector3d> waypoints{
      {150, -80, 120}, {200, -20, 90}, {210, 40, 110}, {160, 90, 140}};
  v1::JobSpec spec;
  for (const auto& w : waypoints)
    *spec.mutable_trajectory()->add_waypoints() = point(w.x(), w.y(), w.z());
  spec.mutable_trajectory()->set_speed_fraction(0.3);
  spec.mutable_trajectory()->set_max_speed_mm_s(
      20.0);  // long enough in sim time for 100 Hz telemetry at speed max
  auto r = c->submit(spec);
  ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
  c->clear_telemetry();
  const v1::Job j = c->wait_job(r.job_id(), 60s);
  ASSERT_EQ(j.state(), v1::JOB_STATE_SUCCEEDED) << j.error().message();
  // Distance of every measured gripper position in the track phase from the path (cscvn).
  gateway::CubicSplineCurve curve(waypoints);
  std::vector<Eigen::Vector3d> path;
  for (int k = 0; k <= 4000; ++k) path.push_back(curve(curve.end_parameter() * k / 4000.0));
  double worst = 0.0;
  int samples = 0;
  for (const auto& t : c->telemetry()) {
    if (t.job_id() != r.job_id() || t.job_phase() != "track") continue;
    const Eigen::Vector3d p(t.gripper().x_mm(), t.gripper().y_mm(), t.gripper().z_mm());
    double best = 1e9;
    for (const auto& q : path) best = std::min(best, (p - q).norm());
    worst = std::max(worst, best);
    ++samples;
  }
  EXPECT_GE(samples, 3) << "too few telemetry frames in the track phase to judge the tracking";
  EXPECT_LT(worst, 2.0) << "worst distance from the path over " << samples << " frames";
  const auto end = fresh_telemetry(*c);
  ASSERT_TRUE(end);
  EXPECT_NEAR(end->gripper().x_mm(), 160.0, 2.0);
  EXPECT_NEAR(end->gripper().y_mm(), 90.0, 2.0);
  EXPECT_NEAR(end->gripper().z_mm(), 140.0, 2.0);
}

TEST_P(Gateway, AnUnreachableTargetIsRefusedWithItsReasonAndTheArmNeverMoves) {
  auto c = connect("unreachable");
  c->subscribe(50);
  const auto before = fresh_telemetry(*c);
  ASSERT_TRUE(before);
  auto r = c->submit(pick_place(point(500, 0, 0), point(-130, 130, 20), v1::OBJECT_KIND_BALL));
  EXPECT_EQ(r.state(), v1::JOB_STATE_REJECTED);
  EXPECT_EQ(r.error().code(), v1::OUTSIDE_WORKSPACE) << r.error().message();
  EXPECT_NE(r.error().message().find("400"), std::string::npos) << r.error().message();
  EXPECT_EQ(r.error().field(), "pick_place.pick");
  // A trajectory whose third waypoint is out of reach: refused naming the sample.
  v1::JobSpec spec;
  *spec.mutable_trajectory()->add_waypoints() = point(150, 0, 150);
  *spec.mutable_trajectory()->add_waypoints() = point(380, 0, 200);
  *spec.mutable_trajectory()->add_waypoints() = point(150, 60, 150);
  auto t = c->submit(spec);
  EXPECT_EQ(t.state(), v1::JOB_STATE_REJECTED);
  EXPECT_NE(t.error().message().find("sample"), std::string::npos) << t.error().message();
  EXPECT_NE(t.error().field().find("trajectory.waypoints["), std::string::npos)
      << t.error().field();
  std::this_thread::sleep_for(300ms);
  const auto after = fresh_telemetry(*c);
  ASSERT_TRUE(after);
  for (int i = 0; i < 6; ++i)
    EXPECT_EQ(before->commanded_servo_deg(i), after->commanded_servo_deg(i)) << "M" << i + 1;
  EXPECT_EQ(c->list_jobs(true).jobs_size(), 0);
}

TEST_P(Gateway, CancelMidJobStopsTheArm) {
  auto c = connect("cancel");
  c->subscribe(100);
  auto r = c->submit(joint_move({20, 60, 120, 60, 90, 73}, 0.05));
  ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
  // Wait until it has moved a little.
  for (int i = 0; i < 2000; ++i) {
    if (c->get_job(r.job_id()).progress() > 0.1) break;
    std::this_thread::sleep_for(1ms);
  }
  const v1::Job cancelled = c->cancel(r.job_id());
  EXPECT_EQ(cancelled.state(), v1::JOB_STATE_CANCELLED);
  EXPECT_EQ(cancelled.error().code(), v1::CANCELLED_BY_CLIENT);
  EXPECT_LT(cancelled.progress(), 1.0);
  std::this_thread::sleep_for(100ms);
  const auto a = fresh_telemetry(*c);
  std::this_thread::sleep_for(300ms);
  const auto b = fresh_telemetry(*c);
  ASSERT_TRUE(a && b);
  for (int i = 0; i < 6; ++i)
    EXPECT_EQ(a->commanded_servo_deg(i), b->commanded_servo_deg(i)) << "M" << i + 1;
  EXPECT_GT(std::abs(a->commanded_servo_deg(0) - 20.0), 1.0) << "the move ran to its end";
  try {
    c->cancel(r.job_id());
    ADD_FAILURE() << "cancelling an ended job should be refused";
  } catch (const ClientError& e) {
    EXPECT_EQ(e.code(), v1::JOB_FINISHED);
  }
}

TEST_P(Gateway, EStopFromASecondClientStopsTheJobAndRefusesNewOnesUntilReset) {
  auto a = connect("worker");
  auto b = connect("supervisor");
  auto r = a->submit(joint_move({20, 60, 120, 60, 90, 73}, 0.05));
  ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED);
  auto queued = a->submit(home());
  ASSERT_EQ(queued.state(), v1::JOB_STATE_QUEUED);
  // Mid-move, however loaded the machine: wait for it to have started.
  for (int i = 0; i < 2000 && a->get_job(r.job_id()).progress() < 0.05; ++i) {
    std::this_thread::sleep_for(1ms);
  }
  b->estop("test");
  const v1::Job j = a->wait_job(r.job_id(), 10s);
  EXPECT_EQ(j.state(), v1::JOB_STATE_FAILED);
  EXPECT_EQ(j.error().code(), v1::ESTOPPED);
  EXPECT_NE(j.error().message().find("supervisor"), std::string::npos) << j.error().message();
  EXPECT_EQ(a->wait_job(queued.job_id(), 10s).state(), v1::JOB_STATE_CANCELLED);
  auto refused = a->submit(home());
  EXPECT_EQ(refused.state(), v1::JOB_STATE_REJECTED);
  EXPECT_EQ(refused.error().code(), v1::ESTOP_ACTIVE);
  b->reset_estop();
  auto again = a->submit(home());
  ASSERT_EQ(again.state(), v1::JOB_STATE_QUEUED) << again.error().message();
  EXPECT_EQ(a->wait_job(again.job_id(), 60s).state(), v1::JOB_STATE_SUCCEEDED);
}

TEST_P(Gateway, TenMonitorsGetEveryEventWhileAnEleventhStallsAndTheJobTimingHolds) {
  auto worker = connect("worker");
  const v1::JobSpec job = joint_move({40, 70, 110, 70, 60, 40});
  // Baseline: the job alone (from home, and back).
  auto base = worker->submit(job);
  const v1::Job baseline = worker->wait_job(base.job_id(), 60s);
  ASSERT_EQ(baseline.state(), v1::JOB_STATE_SUCCEEDED);
  ASSERT_EQ(worker->wait_job(worker->submit(home()).job_id(), 60s).state(),
            v1::JOB_STATE_SUCCEEDED);

  std::vector<std::unique_ptr<Client>> monitors;
  for (int i = 0; i < 10; ++i) {
    monitors.push_back(connect("monitor-" + std::to_string(i)));
    monitors.back()->subscribe(50);
  }
  auto stalled = connect("stalled");
  stalled->subscribe(100);
  stalled->pause_reading(true);
  std::this_thread::sleep_for(200ms);
  auto r = worker->submit(job);
  ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED);
  const v1::Job timed = worker->wait_job(r.job_id(), 60s);
  ASSERT_EQ(timed.state(), v1::JOB_STATE_SUCCEEDED);
  EXPECT_NEAR(timed.finished_s() - timed.started_s(), baseline.finished_s() - baseline.started_s(),
              0.021);
  EXPECT_EQ(timed.planned_duration_s(), baseline.planned_duration_s());
  std::this_thread::sleep_for(200ms);
  for (auto& m : monitors) {
    const v1::Job seen = m->wait_job(r.job_id(), 5s);
    EXPECT_EQ(seen.state(), v1::JOB_STATE_SUCCEEDED);
    std::vector<v1::JobState> states;
    std::uint64_t last_seq = 0;
    for (const auto& e : m->job_events()) {
      if (last_seq) {
        EXPECT_EQ(e.seq(), last_seq + 1) << "a job event was missed";
      }
      last_seq = e.seq();
      if (e.job().job_id() == r.job_id()) states.push_back(e.job().state());
    }
    ASSERT_GE(states.size(), 3u);
    EXPECT_EQ(states.front(), v1::JOB_STATE_QUEUED);
    EXPECT_EQ(states.back(), v1::JOB_STATE_SUCCEEDED);
    EXPECT_GT(m->telemetry_count(), 5u);
  }
  EXPECT_GT(worker->ping().server_time_ns(), 0u);
}

TEST_P(Gateway, AClientThatDisconnectsMidJobDoesNotDisturbIt) {
  auto watcher = connect("watcher");
  watcher->subscribe(10);
  std::uint64_t id = 0;
  {
    auto leaver = connect("leaver");
    auto r = leaver->submit(joint_move({40, 70, 110, 70, 60, 40}, 0.2));
    ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED);
    id = r.job_id();
    std::this_thread::sleep_for(20ms);
  }  // closes the connection
  const v1::Job j = watcher->wait_job(id, 60s);
  EXPECT_EQ(j.state(), v1::JOB_STATE_SUCCEEDED) << j.error().message();
}

TEST_P(Gateway, BadFramesEachGetAnErrorAndTheServerStaysUpForOthers) {
  auto bystander = connect("bystander");
  {  // A body that is not a ClientMessage (wire type 7 does not exist): error, session goes on.
    RawConnection raw(gateway_->port());
    raw.send_bytes(std::string("\x03\x0f\xff\xff", 4));
    auto m = raw.receive();
    ASSERT_TRUE(m);
    ASSERT_TRUE(m->has_error());
    EXPECT_EQ(m->error().code(), v1::MALFORMED_FRAME);
    raw.hello();
    auto w = raw.receive();
    ASSERT_TRUE(w);
    EXPECT_TRUE(w->has_welcome());
  }
  {  // A length prefix of 4 GiB - 1: refused before any body is read, then closed.
    RawConnection raw(gateway_->port());
    raw.send_bytes(std::string("\xff\xff\xff\xff\x0f", 5));
    auto m = raw.receive();
    ASSERT_TRUE(m);
    ASSERT_TRUE(m->has_goodbye());
    EXPECT_EQ(m->goodbye().reason().code(), v1::FRAME_TOO_LARGE);
    EXPECT_FALSE(raw.receive()) << "the connection should be closed";
  }
  {  // A message with no body this server knows (field 99, from a newer client).
    RawConnection raw(gateway_->port());
    raw.hello();
    ASSERT_TRUE(raw.receive());
    raw.send_bytes(std::string("\x05\x08\x07\x9a\x06\x00", 6));  // request_id 7, field 99 (empty)
    auto m = raw.receive();
    ASSERT_TRUE(m);
    ASSERT_TRUE(m->has_error());
    EXPECT_EQ(m->error().code(), v1::UNKNOWN_MESSAGE);
    EXPECT_EQ(m->request_id(), 7u);
  }
  {  // A NaN coordinate.
    auto r = bystander->submit(
        pick_place(point(std::nan(""), 0, 100), point(100, 100, 50), v1::OBJECT_KIND_NONE));
    EXPECT_EQ(r.state(), v1::JOB_STATE_REJECTED);
    EXPECT_EQ(r.error().code(), v1::INVALID_ARGUMENT);
    EXPECT_EQ(r.error().field(), "pick_place.pick.x_mm");
  }
  {  // A request before Hello.
    RawConnection raw(gateway_->port());
    v1::ClientMessage m;
    m.set_request_id(3);
    m.mutable_ping();
    raw.send(m);
    auto e = raw.receive();
    ASSERT_TRUE(e && e->has_error());
    EXPECT_EQ(e->error().code(), v1::HELLO_REQUIRED);
  }
  EXPECT_GT(bystander->ping("still here").server_time_ns(), 0u);
  auto late = connect("late");
  EXPECT_EQ(late->welcome().protocol_version(), 1u);
}

TEST_P(Gateway, SigtermHoldsTheArmEndsTheJobAndTellsTheClients) {
  auto c = connect("shutdown");
  c->subscribe(10);
  auto r = c->submit(joint_move({20, 60, 120, 60, 90, 73}, 0.02));
  ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED);
  std::this_thread::sleep_for(100ms);
  EXPECT_EQ(gateway_->stop(SIGTERM), 0);
  const v1::Job j = c->wait_job(r.job_id(), 5s);
  EXPECT_EQ(j.state(), v1::JOB_STATE_FAILED);
  EXPECT_EQ(j.error().code(), v1::SHUTTING_DOWN);
  EXPECT_NE(j.error().message().find("SIGTERM"), std::string::npos) << j.error().message();
  for (int i = 0; i < 100 && c->connected(); ++i) std::this_thread::sleep_for(10ms);
  ASSERT_TRUE(c->goodbye());
  EXPECT_EQ(c->goodbye()->code(), v1::SHUTTING_DOWN);
}

// A closed terminal (SIGHUP) takes the same road as SIGTERM: hold, end the job, say goodbye.
TEST_P(Gateway, SighupHoldsTheArmAndSaysGoodbyeLikeSigterm) {
  auto c = connect("hangup");
  auto r = c->submit(joint_move({20, 60, 120, 60, 90, 73}, 0.02));
  ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED);
  std::this_thread::sleep_for(100ms);
  EXPECT_EQ(gateway_->stop(SIGHUP), 0) << "the gateway did not exit cleanly on SIGHUP";
  const v1::Job j = c->wait_job(r.job_id(), 5s);
  EXPECT_EQ(j.state(), v1::JOB_STATE_FAILED);
  EXPECT_EQ(j.error().code(), v1::SHUTTING_DOWN);
  EXPECT_NE(j.error().message().find("SIGHUP"), std::string::npos) << j.error().message();
  for (int i = 0; i < 100 && c->connected(); ++i) std::this_thread::sleep_for(10ms);
  ASSERT_TRUE(c->goodbye());
  EXPECT_EQ(c->goodbye()->code(), v1::SHUTTING_DOWN);
}

// A coordinate whose square overflows once crashed the gateway (the spline's chords overflowed
// and a failed factorisation was solved anyway); it is refused naming the waypoint, and the
// gateway goes on serving.
TEST_P(Gateway, AWaypointFarBeyondTheWorkspaceIsRefusedAndTheGatewayLives) {
  auto c = connect("huge");
  v1::JobSpec spec;
  v1::Trajectory* t = spec.mutable_trajectory();
  for (double x : {150.0, 1e308, 150.0}) {
    v1::PointMm* w = t->add_waypoints();
    w->set_x_mm(x);
    w->set_y_mm(x == 150.0 ? 0.0 : 1e308);
    w->set_z_mm(150.0);
  }
  const v1::SubmitJobReply r = c->submit(spec);
  EXPECT_EQ(r.state(), v1::JOB_STATE_REJECTED);
  EXPECT_EQ(r.error().code(), v1::OUTSIDE_WORKSPACE) << r.error().message();
  EXPECT_EQ(r.error().field(), "trajectory.waypoints[1]");
  EXPECT_NO_THROW(c->ping("still here"));
}

INSTANTIATE_TEST_SUITE_P(Backends, Gateway, ::testing::ValuesIn(configs()),
                         [](const ::testing::TestParamInfo<std::string>& param) {
                           std::string name = std::filesystem::path(param.param).stem().string();
                           for (char& ch : name) {
                             if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
                           }
                           return name;
                         });

}  // namespace

// ---------------------------------------------------------------------------------------------
// The slow-consumer path: a subscriber that stops reading while job events keep coming is
// disconnected with SLOW_CONSUMER once more than limits.max_pending_events are waiting for it,
// and nobody else notices. Runs on a copy of the suite's config with a small bound (16) and a
// long grace (so the stalled client can still read its Goodbye once it resumes).

namespace {

/// The YAML config `path` with limits overridden, written to a temporary file; relative paths
/// (arm.urdf, backend.twin.scene) are made absolute (the copy lives elsewhere).
std::string config_with_small_event_bound(const std::string& path) {
  YAML::Node root = YAML::LoadFile(path);
  const std::filesystem::path dir = std::filesystem::absolute(path).parent_path();
  auto absolute = [&](YAML::Node n) {
    if (n && std::filesystem::path(n.as<std::string>()).is_relative())
      n = (dir / n.as<std::string>()).string();
  };
  if (root["arm"]) absolute(root["arm"]["urdf"]);
  if (root["backend"] && root["backend"]["twin"]) absolute(root["backend"]["twin"]["scene"]);
  root["limits"]["max_pending_events"] = 16;
  root["limits"]["slow_client_grace_s"] = 10.0;
  root["limits"]["max_frame_bytes"] = 2 << 20;
  const std::string out = (std::filesystem::temp_directory_path() /
                           ("braccio-slow-consumer-" + std::to_string(getpid()) + ".yaml"))
                              .string();
  std::ofstream(out) << root;
  return out;
}

}  // namespace

TEST_P(Gateway, ASubscriberThatStopsReadingIsDisconnectedAsASlowConsumerAndNobodyElseNotices) {
  const std::string config = config_with_small_event_bound(GetParam());
  gateway_ = std::make_unique<GatewayProcess>(BRACCIO_GATEWAY_EXE, config);
  std::filesystem::remove(config);

  // The stalled client: a tiny receive buffer (no autotuning), subscribed, then it asks for
  // 8 MB of Pong that it does not read, which fills the path and leaves the gateway's writer
  // for it blocked; from then on every response and job event for it waits in its queue.
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  ASSERT_GE(fd, 0);
  const int rcvbuf = 4096;
  setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof rcvbuf);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(gateway_->port());
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
  auto send_all = [&](const std::string& bytes) {
    std::size_t off = 0;
    while (off < bytes.size()) {
      const ssize_t n = ::send(fd, bytes.data() + off, bytes.size() - off, MSG_NOSIGNAL);
      ASSERT_GT(n, 0);
      off += static_cast<std::size_t>(n);
    }
  };
  std::uint64_t rid = 0;
  v1::ClientMessage m;
  m.set_request_id(++rid);
  m.mutable_hello()->set_client_name("stalled");
  m.mutable_hello()->set_protocol_version(1);
  send_all(gateway::encode_wire_frame(m));
  m.Clear();
  m.set_request_id(++rid);
  m.mutable_subscribe()->set_rate_hz(1);
  send_all(gateway::encode_wire_frame(m));
  for (int i = 0; i < 8; ++i) {
    m.Clear();
    m.set_request_id(++rid);
    m.mutable_ping()->set_payload(std::string(1 << 20, 'x'));
    send_all(gateway::encode_wire_frame(m));
  }

  // Meanwhile another client runs jobs: each is at least 3 events (queued, running, done) for
  // every subscriber, 30 in all, well past the bound of 16.
  auto worker = connect("worker");
  std::this_thread::sleep_for(500ms);  // the pings are answered (and stuck) first
  std::vector<std::uint64_t> ids;
  for (int i = 0; i < 10; ++i) {
    auto r = worker->submit(home(1.0));
    ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
    ids.push_back(r.job_id());
  }
  for (std::uint64_t id : ids)
    EXPECT_EQ(worker->wait_job(id, 30s).state(), v1::JOB_STATE_SUCCEEDED);

  // The stalled client reads again: what was already on its way, then a Goodbye saying
  // SLOW_CONSUMER, then the end of the stream.
  timeval tv{10, 0};
  setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  gateway::WireFrameDecoder decoder(64u << 20);
  std::optional<v1::Error> goodbye;
  std::size_t pongs = 0, events = 0;
  bool eof = false;
  std::array<char, 65536> buf;
  while (!eof) {
    const ssize_t n = ::read(fd, buf.data(), buf.size());
    if (n <= 0) {
      eof = n == 0;
      break;
    }
    std::string_view data(buf.data(), static_cast<std::size_t>(n));
    while (!data.empty()) {
      const auto st = decoder.next(data);
      if (st == gateway::WireFrameDecoder::Status::kNeedMore) break;
      ASSERT_EQ(st, gateway::WireFrameDecoder::Status::kFrame);
      v1::ServerMessage s;
      ASSERT_TRUE(s.ParseFromString(decoder.body()));
      if (s.has_pong()) ++pongs;
      if (s.has_job_event()) ++events;
      if (s.has_goodbye()) goodbye = s.goodbye().reason();
    }
  }
  close(fd);
  EXPECT_TRUE(eof) << "the gateway did not close the stalled client's connection";
  ASSERT_TRUE(goodbye.has_value()) << "no Goodbye (pongs " << pongs << ", events " << events << ")";
  EXPECT_EQ(goodbye->code(), v1::SLOW_CONSUMER) << goodbye->message();
  EXPECT_NE(goodbye->message().find("16"), std::string::npos) << goodbye->message();
  EXPECT_LT(events, 30u) << "it was disconnected, so it cannot have received every event";

  // Everyone else carries on.
  EXPECT_TRUE(worker->connected());
  EXPECT_NO_THROW(worker->ping());
  auto r = worker->submit(home(1.0));
  ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED);
  EXPECT_EQ(worker->wait_job(r.job_id(), 30s).state(), v1::JOB_STATE_SUCCEEDED);
}
