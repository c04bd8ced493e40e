// The gateway as users see it: a real braccio-gateway process (started per test on an
// ephemeral port) spoken to over TCP only, through braccio::Client or a raw socket.
// Parametrised by the gateway's config so that the same suite runs against every backend:
// set BRACCIO_INTEGRATION_CONFIGS to a colon-separated list of configs (default: the twin at
// speed max). Checks that need what a backend cannot measure are skipped on it.
// Every wait has its own deadline and fails the test with a message when it passes (the
// client's request timeout, wait_job's, poll() on raw sockets): none is left to CTest's timeout.

#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <unistd.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <sstream>
#include <thread>

#include "braccio/client/client.hpp"
#include "braccio/common/build_paths.hpp"
#include "braccio/planning/spline.hpp"
#include "gateway_process.hpp"
#include "test_support.hpp"

using namespace braccio;
using namespace braccio::testing;
using namespace std::chrono_literals;

namespace {

/// The configs the suite runs on: BRACCIO_INTEGRATION_CONFIGS if set, else those this build can
/// run (BRACCIO_TEST_CONFIGS, from CMake); each a path, or the name of a shipped config.
std::vector<std::string> configs() {
  const char* env = std::getenv("BRACCIO_INTEGRATION_CONFIGS");
  std::string list = env && *env ? env : BRACCIO_TEST_CONFIGS;
  std::vector<std::string> out;
  std::stringstream ss(list);
  for (std::string item; std::getline(ss, item, ':');) {
    if (item.empty()) continue;
    const bool a_path = item.find('/') != std::string::npos || item.ends_with(".yaml");
    out.push_back(a_path ? item : (build_paths::config_dir() / (item + ".yaml")).string());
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

/// The first telemetry frame (received from now on) for which `good` holds, within `timeout`.
std::optional<v1::Telemetry> telemetry_until(Client& c,
                                             const std::function<bool(const v1::Telemetry&)>& good,
                                             Duration timeout = std::chrono::seconds(5)) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  c.next_telemetry(std::chrono::milliseconds(0));
  while (std::chrono::steady_clock::now() < deadline) {
    auto t = c.next_telemetry(deadline - std::chrono::steady_clock::now());
    if (t && good(*t)) return t;
  }
  return std::nullopt;
}

/// Polls `done` every millisecond until it holds or `timeout` passes; returns whether it held.
bool eventually(const std::function<bool()>& done, Duration timeout = std::chrono::seconds(5)) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (!done()) {
    if (std::chrono::steady_clock::now() >= deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  return true;
}

/// The directory of the project's assets.
const std::filesystem::path& assets_dir() { return build_paths::assets(); }

bool is_twin(const std::string& config) {
  const YAML::Node root = YAML::LoadFile(config);
  return root["backend"] && root["backend"]["kind"] &&
         root["backend"]["kind"].as<std::string>() == "twin";
}

/// The YAML config `path` changed by `edit`, written to a temporary file named after `tag`;
/// relative paths (arm.urdf, backend.twin.scene) are made absolute (the copy lives elsewhere).
/// The caller removes it once the gateway has started (it reads its config before it listens).
std::string edited_config(const std::string& path, const std::string& tag,
                          const std::function<void(YAML::Node&)>& edit) {
  YAML::Node root = YAML::LoadFile(path);
  const std::filesystem::path dir = std::filesystem::absolute(path).parent_path();
  auto absolute = [&](YAML::Node n) {
    if (n && std::filesystem::path(n.as<std::string>()).is_relative())
      n = (dir / n.as<std::string>()).string();
  };
  if (root["arm"]) absolute(root["arm"]["urdf"]);
  if (root["backend"] && root["backend"]["twin"]) absolute(root["backend"]["twin"]["scene"]);
  edit(root);
  const std::string out = (std::filesystem::temp_directory_path() /
                           ("braccio-" + tag + "-" + std::to_string(getpid()) + ".yaml"))
                              .string();
  std::ofstream(out) << root;
  return out;
}

class Gateway : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    gateway_ = std::make_unique<GatewayProcess>(build_paths::gateway(), GetParam());
  }
  void TearDown() override {
    gateway_.reset();  // stopped with SIGTERM; GatewayProcess fails the test unless it exits 0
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
  const v1::Capabilities& caps = c->welcome().capabilities();
  if (!caps.object_poses() && !caps.predicted_object_poses())
    GTEST_SKIP() << "the backend neither sees nor predicts the objects";
  // Each job says where its object ended, measured or predicted (a Mega's shadow twin).
  for (const v1::Job* j : {&b1, &b2}) {
    ASSERT_TRUE(j->has_place_error_mm()) << j->label();
    EXPECT_LT(j->place_error_mm(), 5.0) << j->label();
    ASSERT_EQ(j->final_objects_size(), 2) << j->label();
    EXPECT_EQ(j->final_objects(0).predicted(), caps.predicted_object_poses());
  }
  if (!caps.object_poses()) GTEST_SKIP() << "the backend cannot see the objects";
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

// The lab report's box put down at (-60, 150) mm: the job's placement error is the one the
// telemetry shows, and past limits.place_tolerance_mm it is a warning (the job still succeeds).
TEST_P(Gateway, APickPlaceSaysHowFarFromThePlacePointTheObjectEndedAndWarnsPastTheTolerance) {
  auto c = connect("placement");
  if (!c->welcome().capabilities().object_poses())
    GTEST_SKIP() << "the backend cannot see the objects";
  const double tolerance_mm = c->welcome().limits().place_tolerance_mm();
  EXPECT_EQ(tolerance_mm, 5.0);
  c->subscribe(20);
  auto r = c->submit(pick_place(point(160, -200, 20), point(-60, 150, 20), v1::OBJECT_KIND_BOX));
  ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
  const v1::Job j = c->wait_job(r.job_id(), 120s);
  ASSERT_EQ(j.state(), v1::JOB_STATE_SUCCEEDED) << j.error().message();
  ASSERT_TRUE(j.has_place_error_mm());
  auto t = fresh_telemetry(*c);
  ASSERT_TRUE(t);
  const auto* box = object(*t, "box");
  ASSERT_TRUE(box);
  const double seen_mm = std::hypot(box->pose().x_mm() + 60.0, box->pose().y_mm() - 150.0);
  EXPECT_NEAR(j.place_error_mm(), seen_mm, 0.5) << "the job's figure is the box's end";
  std::printf("the box put down at (-60, 150) mm ended %.1f mm off\n", j.place_error_mm());
  const bool warned = std::any_of(j.warnings().begin(), j.warnings().end(), [](const auto& w) {
    return w.rfind("the box ended ", 0) == 0 &&
           w.find("past limits.place_tolerance_mm") != std::string::npos;
  });
  EXPECT_EQ(warned, j.place_error_mm() > tolerance_mm) << j.place_error_mm() << " mm";
}

// Teach and replay: what `braccio record --trajectory` writes (the backend's clock and the
// commanded servo angles, at 50 Hz).
struct Recording {
  std::vector<double> time_s;
  std::vector<std::array<double, 6>> servo_deg;
  /// The servo angles at `t`, straight between the poses either side (nothing outside them).
  std::optional<std::array<double, 6>> at(double t) const {
    const auto after = std::upper_bound(time_s.begin(), time_s.end(), t);
    if (after == time_s.begin() || after == time_s.end()) return std::nullopt;
    const std::size_t i = static_cast<std::size_t>(after - time_s.begin());
    const double u = (t - time_s[i - 1]) / (time_s[i] - time_s[i - 1]);
    std::array<double, 6> q{};
    for (std::size_t j = 0; j < 6; ++j)
      q[j] = servo_deg[i - 1][j] + u * (servo_deg[i][j] - servo_deg[i - 1][j]);
    return q;
  }
  /// When the arm first moves (a servo 0.5 degree off the first pose).
  double motion_start_s() const {
    for (std::size_t i = 0; i < time_s.size(); ++i) {
      for (std::size_t j = 0; j < 6; ++j)
        if (std::abs(servo_deg[i][j] - servo_deg[0][j]) > 0.5) return time_s[i];
    }
    return time_s.empty() ? 0.0 : time_s.back();
  }
};

Recording read_recording(const std::filesystem::path& file) {
  std::ifstream in(file);
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line, "time_s,M1,M2,M3,M4,M5,M6");
  Recording r;
  while (std::getline(in, line)) {
    std::istringstream row(line);
    double t = 0.0;
    char comma = 0;
    std::array<double, 6> q{};
    row >> t;
    for (double& v : q) row >> comma >> v;
    if (!row) {
      ADD_FAILURE() << file << ": not time_s,M1..M6: " << line;
      break;
    }
    if (!r.time_s.empty()) {
      EXPECT_GT(t, r.time_s.back()) << "times increase";
    }
    r.time_s.push_back(t);
    r.servo_deg.push_back(q);
  }
  return r;
}

// `braccio record --trajectory FILE` as a child, from its start to a SIGINT.
class Recorder {
 public:
  Recorder(std::uint16_t port, const std::filesystem::path& file)
      : process_({build_paths::cli().string(), "--port", std::to_string(port), "record",
                  file.string(), "--trajectory", "--rate", "50"}) {
    std::this_thread::sleep_for(500ms);  // connected and subscribed
  }
  int stop() { return process_.stop(SIGINT, 5000ms); }

 private:
  ChildProcess process_;
};

// A move recorded with the CLI replays through `braccio trajectory --interpolation
// shape-preserving` within 1 degree of the recording, on every backend, the gripper closing to
// its limit (73) and staying there (a cubic spline may swing past it: planner_test). A twin
// paced at max is paced to the wall clock here, or 50 Hz of wall clock would hold few poses.
TEST_P(Gateway, AMoveRecordedWithTheCliReplaysWithinADegreeOfTheRecording) {
  const v1::Welcome probe = connect("probe")->welcome();
  if (probe.backend() == v1::BACKEND_KIND_MEGA && probe.capabilities().measured_joints()) {
    // Left open (issue 23's note): with the firmware driving the twin, Telemetry's commanded
    // pose is the setpoint matched to the pulse the twin last saw, which can name a neighbour
    // a frame away: the recording holds accelerations the arm never made (11778 deg/s^2 for
    // 6000), and its replay is refused LIMIT_EXCEEDED.
    GTEST_SKIP() << "the commanded pose this backend reports is matched from pulses";
  }
  const double pacing = probe.pacing_factor();
  if (pacing == 0.0 || pacing > 1.5) {
    gateway_.reset();
    gateway_ = std::make_unique<GatewayProcess>(
        build_paths::gateway(), GetParam(),
        std::vector<std::string>{"--set", "backend.twin.pacing=realtime"});
  }
  auto c = connect("teach");
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("braccio-teach-" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const auto taught = dir / "taught.csv", replayed = dir / "replayed.csv";
  {
    Recorder recorder(gateway_->port(), taught);
    // The gripper opens on the way out and closes to its limit (73) on the way home.
    for (const v1::JobSpec& spec : {joint_move({40, 70, 110, 70, 60, 20}, 0.2), home(0.2)}) {
      const auto r = c->submit(spec);
      ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
      ASSERT_EQ(c->wait_job(r.job_id(), 60s).state(), v1::JOB_STATE_SUCCEEDED);
    }
    std::this_thread::sleep_for(300ms);
    ASSERT_EQ(recorder.stop(), 0);
  }
  const Recording recording = read_recording(taught);
  ASSERT_GT(recording.time_s.size(), 100u) << "two seconds of poses at 50 Hz at the least";
  const std::string cli = build_paths::cli().string() + " --port " +
                          std::to_string(gateway_->port()) + " trajectory " + taught.string();
  {
    Recorder recorder(gateway_->port(), replayed);
    const auto [status, out] = run_command(cli + " --interpolation shape-preserving");
    ASSERT_EQ(status, 0) << out;
    std::this_thread::sleep_for(300ms);
    ASSERT_EQ(recorder.stop(), 0);
  }
  const Recording replay = read_recording(replayed);
  // The replay against the recording, on the backend's clock, at the shift that fits best (the
  // two motions' starts are found a frame apart at most). Each pose is matched within one servo
  // frame of its time: a Mega's telemetry stamps a pose when its status arrives, not at its
  // frame, so either recording may hold a pose a frame early or late.
  const auto off_by = [&](std::size_t i, double shift) -> std::optional<double> {
    std::optional<double> least;
    for (int ms = -20; ms <= 20; ms += 2) {
      const auto q = recording.at(replay.time_s[i] + shift + ms * 1e-3);
      if (!q) continue;
      double worst = 0.0;
      for (std::size_t j = 0; j < 6; ++j)
        worst = std::max(worst, std::abs((*q)[j] - replay.servo_deg[i][j]));
      least = std::min(least.value_or(worst), worst);
    }
    return least;
  };
  const double shift0 = recording.motion_start_s() - replay.motion_start_s();
  double best = 1e9, best_shift = 0.0;
  for (int ms = -100; ms <= 100; ms += 2) {
    const double shift = shift0 + ms * 1e-3;
    double worst = 0.0;
    int compared = 0;
    for (std::size_t i = 0; i < replay.time_s.size(); ++i) {
      if (const auto off = off_by(i, shift)) worst = std::max(worst, *off), ++compared;
    }
    if (compared > 80 && worst < best) best = worst, best_shift = shift;
  }
  std::printf("replayed within %.3f deg of the recording (%zu poses; shift %.3f s)\n", best,
              recording.time_s.size(), best_shift);
  EXPECT_LE(best, 1.0);
  std::filesystem::remove_all(dir);
}

// Named poses: saved where the arm is commanded, listed by name, gone to with the CLI, deleted;
// each refusal names what was wrong.
TEST_P(Gateway, APoseSavedWhereTheArmIsIsListedAndTheCliGoesBackToIt) {
  auto c = connect("teacher");
  const std::array<double, 6> there{40, 70, 110, 70, 60, 20};
  const auto moved = c->submit(joint_move(there, 0.5));
  ASSERT_EQ(moved.state(), v1::JOB_STATE_QUEUED) << moved.error().message();
  ASSERT_EQ(c->wait_job(moved.job_id(), 60s).state(), v1::JOB_STATE_SUCCEEDED);
  const v1::Pose saved = c->save_pose("over-there");
  ASSERT_EQ(saved.servo_deg_size(), 6);
  for (int i = 0; i < 6; ++i) EXPECT_NEAR(saved.servo_deg(i), there[i], 0.01) << "M" << i + 1;
  EXPECT_EQ(saved.saved_by(), "teacher");
  ASSERT_EQ(c->wait_job(c->submit(home(0.5)).job_id(), 60s).state(), v1::JOB_STATE_SUCCEEDED);
  c->save_pose("home");
  const v1::PoseList list = c->list_poses();
  ASSERT_EQ(list.poses_size(), 2);
  EXPECT_EQ(list.poses(0).name(), "home");
  EXPECT_EQ(list.poses(1).name(), "over-there");

  const std::string cli =
      build_paths::cli().string() + " --port " + std::to_string(gateway_->port()) + " pose ";
  {
    const auto [status, out] = run_command(cli + "go over-there --speed 0.5");
    ASSERT_EQ(status, 0) << out;
    EXPECT_NE(out.find("SUCCEEDED"), std::string::npos) << out;
  }
  c->subscribe(20);
  auto t = fresh_telemetry(*c);
  ASSERT_TRUE(t);
  for (int i = 0; i < 6; ++i)
    EXPECT_NEAR(t->commanded_servo_deg(i), there[i], 0.01) << "M" << i + 1;
  {
    const auto [status, out] = run_command(cli + "go nowhere");
    EXPECT_NE(status, 0) << out;
    EXPECT_NE(out.find("no saved pose is named 'nowhere'"), std::string::npos) << out;
  }
  try {
    c->save_pose("two words");
    ADD_FAILURE() << "a name with a space should be refused";
  } catch (const ClientError& e) {
    EXPECT_EQ(e.code(), v1::INVALID_ARGUMENT);
    EXPECT_NE(std::string(e.what()).find("no spaces"), std::string::npos) << e.what();
  }
  c->delete_pose("home");
  try {
    c->delete_pose("home");
    ADD_FAILURE() << "deleting a pose twice should be refused";
  } catch (const ClientError& e) {
    EXPECT_EQ(e.code(), v1::POSE_NOT_FOUND) << e.what();
  }
  EXPECT_EQ(c->list_poses().poses_size(), 1);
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
  // The stalled monitor must not slow the job: at most one 20 ms frame slower. Both ends are
  // stamped from the backend's status reports, so each may land a report late; on a loaded
  // machine the baseline itself can come out a frame long, which makes the timed run look
  // faster. Faster is allowed by two frames; the plans are equal below, so nothing was cut.
  const double slower_by =
      (timed.finished_s() - timed.started_s()) - (baseline.finished_s() - baseline.started_s());
  EXPECT_LE(slower_by, 0.021) << "the job ran slower with ten monitors and a stalled one";
  EXPECT_GE(slower_by, -0.041) << "the job ran much faster than alone: was it cut short?";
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
  // The eleventh read nothing all along: its few events are far under the bound
  // (limits.max_pending_events), so it is still connected and told nothing; once it reads again
  // it gets every event it missed, gapless and in order, ending with the job's success.
  EXPECT_TRUE(stalled->connected()) << "the stalled monitor was disconnected: "
                                    << (stalled->goodbye() ? stalled->goodbye()->message() : "");
  EXPECT_FALSE(stalled->goodbye()) << stalled->goodbye()->message();
  stalled->pause_reading(false);
  const v1::Job seen = stalled->wait_job(r.job_id(), 5s);
  EXPECT_EQ(seen.state(), v1::JOB_STATE_SUCCEEDED);
  std::vector<v1::JobState> states;
  std::uint64_t last_seq = 0;
  for (const auto& e : stalled->job_events()) {
    if (last_seq) {
      EXPECT_EQ(e.seq(), last_seq + 1) << "the stalled monitor missed a job event";
    }
    last_seq = e.seq();
    if (e.job().job_id() == r.job_id()) states.push_back(e.job().state());
  }
  ASSERT_GE(states.size(), 3u);
  EXPECT_EQ(states.front(), v1::JOB_STATE_QUEUED);
  EXPECT_EQ(states.back(), v1::JOB_STATE_SUCCEEDED);
  EXPECT_TRUE(stalled->connected());
  EXPECT_GT(stalled->ping().server_time_ns(), 0u);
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
    EXPECT_TRUE(raw.closed_by_peer()) << "the connection should be closed";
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

// --- Refusals through the gateway ---------------------------------------------------------------

TEST_P(Gateway, AFullQueueRefusesTheNextJobAsQueueFullUntilOneIsCancelled) {
  // Slow moves at 1 % of the rated speed: the first runs 30 s of motion (M1 90 -> 0 at
  // 3 deg/s), the others 60 s each (M1 0 <-> 180), so none ends while the queue fills: on the
  // wall clock, as every backend but a twin at speed max runs (there the first would end in about
  // 1 s), so the twin is paced to it here; and a queue of 4, so that filling it (a plan and, on
  // the Mega, a dry run of 60 s of motion each) takes far less than 30 s in a sanitizer build too.
  std::vector<std::string> extra{"--set", "limits.max_queue_depth=4"};
  if (is_twin(GetParam())) extra.insert(extra.end(), {"--set", "backend.twin.pacing=realtime"});
  gateway_ = std::make_unique<GatewayProcess>(build_paths::gateway(), GetParam(), extra);
  auto c = connect("filler");
  const std::uint32_t depth = c->welcome().limits().max_queue_depth();
  ASSERT_GE(depth, 1u);
  ASSERT_LE(depth, 64u) << "too deep a queue to fill in a test";
  const std::array<double, 6> a{0, 90, 90, 90, 90, 73}, b{180, 90, 90, 90, 90, 73};
  std::vector<std::uint64_t> ids;
  for (std::uint32_t i = 0; i <= depth; ++i) {  // the running one, then `depth` queued
    auto r = c->submit(joint_move(i % 2 ? b : a, 0.01));
    ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED) << "job " << i << ": " << r.error().message();
    ids.push_back(r.job_id());
  }
  auto full = c->submit(joint_move(b, 0.01));
  EXPECT_EQ(full.state(), v1::JOB_STATE_REJECTED);
  EXPECT_EQ(full.job_id(), 0u);
  EXPECT_EQ(full.error().code(), v1::QUEUE_FULL) << full.error().message();
  EXPECT_NE(full.error().message().find(std::to_string(depth)), std::string::npos)
      << full.error().message();
  EXPECT_EQ(c->get_job(ids.front()).state(), v1::JOB_STATE_RUNNING)
      << "the first job ended while the queue filled: the refusal above proves nothing";
  EXPECT_EQ(c->list_jobs(false).jobs_size(), static_cast<int>(depth) + 1);
  // Cancelling a queued job makes room for exactly one.
  const v1::Job cancelled = c->cancel(ids.back());
  EXPECT_EQ(cancelled.state(), v1::JOB_STATE_CANCELLED);
  EXPECT_EQ(cancelled.error().code(), v1::CANCELLED_BY_CLIENT);
  ids.pop_back();
  auto again = c->submit(joint_move(depth % 2 ? b : a, 0.01));
  ASSERT_EQ(again.state(), v1::JOB_STATE_QUEUED) << again.error().message();
  ids.push_back(again.job_id());
  EXPECT_EQ(c->submit(joint_move(b, 0.01)).error().code(), v1::QUEUE_FULL);
  // Every one cancelled, newest first, the running one last: nothing is left to run.
  for (auto it = ids.rbegin(); it != ids.rend(); ++it) {
    const v1::Job j = c->cancel(*it);
    EXPECT_EQ(j.state(), v1::JOB_STATE_CANCELLED) << "job " << *it;
  }
  EXPECT_EQ(c->list_jobs(false).jobs_size(), 0);
}

TEST_P(Gateway, AHelloWithoutTheConfiguredTokenIsRefusedAsUnauthenticated) {
  const std::string config = edited_config(
      GetParam(), "token", [](YAML::Node& root) { root["auth"]["token"] = "s3cret"; });
  gateway_ = std::make_unique<GatewayProcess>(build_paths::gateway(), config);
  std::filesystem::remove(config);
  Client::Options o;
  o.port = gateway_->port();
  o.client_name = "intruder";
  o.timeout = 5s;
  for (const char* token : {"", "wrong", "s3cret "}) {
    o.token = token;
    try {
      Client::connect(o);
      ADD_FAILURE() << "Hello with token '" << token << "' was welcomed";
    } catch (const ClientError& e) {
      EXPECT_EQ(e.code(), v1::UNAUTHENTICATED) << "token '" << token << "': " << e.what();
      EXPECT_EQ(e.error().field(), "hello.token");
    }
  }
  {  // A refused Hello is answered, then the connection is closed: no second guess on it.
    RawConnection raw(gateway_->port());
    raw.hello("raw", 1, "wrong");
    auto refused = raw.receive();
    ASSERT_TRUE(refused && refused->has_error());
    EXPECT_EQ(refused->error().code(), v1::UNAUTHENTICATED);
    EXPECT_EQ(refused->request_id(), 1u);
    auto goodbye = raw.receive();
    ASSERT_TRUE(goodbye && goodbye->has_goodbye());
    EXPECT_EQ(goodbye->goodbye().reason().code(), v1::UNAUTHENTICATED);
    EXPECT_TRUE(raw.closed_by_peer()) << "the Goodbye is the last message";
  }
  o.token = "s3cret";
  auto c = Client::connect(o);
  EXPECT_EQ(c->welcome().protocol_version(), 1u);
  EXPECT_GT(c->ping("in").server_time_ns(), 0u);
}

TEST_P(Gateway, AHelloOfAnotherProtocolVersionIsRefusedNamingBoth) {
  RawConnection raw(gateway_->port());
  raw.hello("future", 2);
  auto m = raw.receive();
  ASSERT_TRUE(m && m->has_error());
  EXPECT_EQ(m->error().code(), v1::PROTOCOL_VERSION_MISMATCH) << m->error().message();
  EXPECT_EQ(m->error().field(), "hello.protocol_version");
  EXPECT_NE(m->error().message().find("= 2"), std::string::npos) << m->error().message();
  EXPECT_NE(m->error().message().find("speaks 1"), std::string::npos) << m->error().message();
  v1::ClientMessage ping;
  ping.set_request_id(2);
  ping.mutable_ping();
  raw.send(ping);
  auto later = raw.receive();
  ASSERT_TRUE(later && later->has_error());
  EXPECT_EQ(later->error().code(), v1::HELLO_REQUIRED);
  raw.hello("present", 1);
  auto w = raw.receive();
  ASSERT_TRUE(w && w->has_welcome());
  EXPECT_EQ(w->welcome().protocol_version(), 1u);
}

TEST_P(Gateway, AJobIdNobodyWasGivenIsNotFoundAndAnEndedOneIsFinished) {
  auto c = connect("lost");
  auto expect_not_found = [](const std::function<void()>& call, const std::string& what) {
    try {
      call();
      ADD_FAILURE() << what << " of an unknown job was answered";
    } catch (const ClientError& e) {
      EXPECT_EQ(e.code(), v1::JOB_NOT_FOUND) << what << ": " << e.what();
      EXPECT_EQ(e.error().field(), "job_id") << what;
      EXPECT_NE(std::string(e.what()).find("987654"), std::string::npos) << e.what();
    }
  };
  expect_not_found([&] { c->get_job(987654); }, "GetJob");
  expect_not_found([&] { c->cancel(987654); }, "CancelJob");
  auto r = c->submit(joint_move({80, 95, 85, 95, 90, 60}, 1.0));
  ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
  ASSERT_EQ(c->wait_job(r.job_id(), 10s).state(), v1::JOB_STATE_SUCCEEDED);
  EXPECT_EQ(c->get_job(r.job_id()).state(), v1::JOB_STATE_SUCCEEDED);
  try {
    c->cancel(r.job_id());
    ADD_FAILURE() << "cancelling an ended job was answered";
  } catch (const ClientError& e) {
    EXPECT_EQ(e.code(), v1::JOB_FINISHED) << e.what();
  }
}

TEST_P(Gateway, PosesIntoTheTableAreRefusedAsBelowFloorAndNothingMoves) {
  auto c = connect("floor");
  c->subscribe(50);
  const auto before = fresh_telemetry(*c);
  ASSERT_TRUE(before);
  // The forearm through the table (the gripper centre itself 29.5 mm up).
  auto j = c->submit(joint_move({90, 165, 180, 0, 90, 73}));
  EXPECT_EQ(j.state(), v1::JOB_STATE_REJECTED);
  EXPECT_EQ(j.error().code(), v1::BELOW_FLOOR) << j.error().message();
  EXPECT_EQ(j.error().field(), "joint_move.servo_deg");
  EXPECT_NE(j.error().message().find("forearm"), std::string::npos) << j.error().message();
  EXPECT_NE(j.error().message().find("margin 3.00 mm"), std::string::npos) << j.error().message();
  // A pick 2 mm above the table: the fingertips would go 12 mm further down.
  auto p = c->submit(pick_place(point(150, 0, 2), point(-130, 130, 20), v1::OBJECT_KIND_BALL));
  EXPECT_EQ(p.state(), v1::JOB_STATE_REJECTED);
  EXPECT_EQ(p.error().code(), v1::BELOW_FLOOR) << p.error().message();
  EXPECT_EQ(p.error().field(), "pick_place.pick");
  EXPECT_NE(p.error().message().find("floor guard"), std::string::npos) << p.error().message();
  // A joint-space trajectory whose second waypoint is that pose.
  v1::JobSpec t;
  for (const auto& [time, servo] :
       {std::pair{0.0, std::array<double, 6>{90, 90, 90, 90, 90, 73}},
        std::pair{1.0, std::array<double, 6>{90, 165, 180, 0, 90, 73}}}) {
    v1::JointWaypoint* w = t.mutable_trajectory()->add_joint_waypoints();
    w->set_time_s(time);
    for (double d : servo) w->add_servo_deg(d);
  }
  auto tr = c->submit(t);
  EXPECT_EQ(tr.state(), v1::JOB_STATE_REJECTED);
  EXPECT_EQ(tr.error().code(), v1::BELOW_FLOOR) << tr.error().message();
  EXPECT_EQ(tr.error().field(), "trajectory.joint_waypoints[1]");
  EXPECT_EQ(c->list_jobs(true).jobs_size(), 0);
  const auto after = fresh_telemetry(*c);
  ASSERT_TRUE(after);
  for (int i = 0; i < 6; ++i)
    EXPECT_EQ(before->commanded_servo_deg(i), after->commanded_servo_deg(i)) << "M" << i + 1;
}

TEST_P(Gateway, APointInTheWorkspaceNoPoseReachesIsRefusedAsUnreachable) {
  auto c = connect("unreachable");
  // (121, 0, 10) mm: inside the workspace (just outside its cylinder) and within reach, but so
  // close to the base and so low that no approach angle keeps every joint within its range.
  auto r = c->submit(pick_place(point(121, 0, 10), point(-130, 130, 20), v1::OBJECT_KIND_BALL));
  EXPECT_EQ(r.state(), v1::JOB_STATE_REJECTED);
  EXPECT_EQ(r.error().code(), v1::UNREACHABLE) << r.error().message();
  EXPECT_EQ(r.error().field(), "pick_place.pick");
  EXPECT_NE(r.error().message().find("(121.0, 0.0, 10.0) mm"), std::string::npos)
      << r.error().message();
  EXPECT_NE(r.error().message().find("servo range"), std::string::npos) << r.error().message();
  auto place = c->submit(pick_place(point(150, 100, 20), point(121, 0, 10), v1::OBJECT_KIND_BALL));
  EXPECT_EQ(place.state(), v1::JOB_STATE_REJECTED);
  EXPECT_EQ(place.error().code(), v1::UNREACHABLE) << place.error().message();
  EXPECT_EQ(place.error().field(), "pick_place.place");
  EXPECT_EQ(c->list_jobs(true).jobs_size(), 0);
}

// --- Jobs ---------------------------------------------------------------------------------------

TEST_P(Gateway, ListJobsWithoutFinishedJobsShowsOnlyTheRunningAndTheQueued) {
  auto c = connect("lister");
  auto done = c->submit(joint_move({80, 95, 85, 95, 90, 60}, 1.0));
  ASSERT_EQ(done.state(), v1::JOB_STATE_QUEUED) << done.error().message();
  ASSERT_EQ(c->wait_job(done.job_id(), 10s).state(), v1::JOB_STATE_SUCCEEDED);
  auto running = c->submit(joint_move({20, 60, 120, 60, 90, 73}, 0.01));  // 20 s of motion
  ASSERT_EQ(running.state(), v1::JOB_STATE_QUEUED) << running.error().message();
  auto queued = c->submit(home(0.5));
  ASSERT_EQ(queued.state(), v1::JOB_STATE_QUEUED) << queued.error().message();
  ASSERT_TRUE(
      eventually([&] { return c->get_job(running.job_id()).state() == v1::JOB_STATE_RUNNING; }));

  const v1::JobList live = c->list_jobs(false);
  ASSERT_EQ(live.jobs_size(), 2) << live.DebugString();
  // Most recent first.
  EXPECT_EQ(live.jobs(0).job_id(), queued.job_id());
  EXPECT_EQ(live.jobs(0).state(), v1::JOB_STATE_QUEUED);
  EXPECT_EQ(live.jobs(1).job_id(), running.job_id());
  EXPECT_EQ(live.jobs(1).state(), v1::JOB_STATE_RUNNING);
  const v1::JobList all = c->list_jobs(true);
  ASSERT_EQ(all.jobs_size(), 3) << all.DebugString();
  EXPECT_EQ(all.jobs(2).job_id(), done.job_id());
  EXPECT_EQ(all.jobs(2).state(), v1::JOB_STATE_SUCCEEDED);

  EXPECT_EQ(c->cancel(queued.job_id()).state(), v1::JOB_STATE_CANCELLED);
  EXPECT_EQ(c->cancel(running.job_id()).state(), v1::JOB_STATE_CANCELLED);
  EXPECT_EQ(c->list_jobs(false).jobs_size(), 0);
  EXPECT_EQ(c->list_jobs(true).jobs_size(), 3);
}

TEST_P(Gateway, AGripperJobOpensThePadsToTheWidthAskedAndClosesThem) {
  auto c = connect("gripper");
  c->subscribe(50);
  const auto before = fresh_telemetry(*c);
  ASSERT_TRUE(before);
  // 60 mm between the pads: 30 mm per finger at 0.714 mm per servo degree from 73 (closed).
  const double open_servo = 73.0 - 30.0 / (5.0 / 7.0);
  auto r = c->submit(gripper(60.0, 1.0));
  ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
  const v1::Job opened = c->wait_job(r.job_id(), 10s);
  ASSERT_EQ(opened.state(), v1::JOB_STATE_SUCCEEDED) << opened.error().message();
  EXPECT_EQ(opened.kind(), v1::JOB_KIND_GRIPPER);
  ASSERT_EQ(opened.phases_size(), 1);
  EXPECT_EQ(opened.phases(0), "open");
  EXPECT_GT(opened.planned_duration_s(), 0.0);
  const bool measured = c->welcome().capabilities().gripper_pose();
  const auto open = telemetry_until(*c, [&](const v1::Telemetry& t) {
    return std::abs(t.commanded_servo_deg(5) - open_servo) < 1e-6 &&
           (!measured || std::abs(t.gripper_opening_mm() - 60.0) < 1.0);
  });
  ASSERT_TRUE(open) << "the pads never stood 60 mm apart; last: "
                    << (c->latest_telemetry() ? c->latest_telemetry()->DebugString() : "none");
  for (int i = 0; i < 5; ++i)
    EXPECT_EQ(open->commanded_servo_deg(i), before->commanded_servo_deg(i)) << "M" << i + 1;

  auto shut = c->submit(gripper(0.0, 1.0));
  ASSERT_EQ(shut.state(), v1::JOB_STATE_QUEUED) << shut.error().message();
  const v1::Job closed = c->wait_job(shut.job_id(), 10s);
  ASSERT_EQ(closed.state(), v1::JOB_STATE_SUCCEEDED) << closed.error().message();
  ASSERT_EQ(closed.phases_size(), 1);
  EXPECT_EQ(closed.phases(0), "close");
  EXPECT_TRUE(telemetry_until(*c, [&](const v1::Telemetry& t) {
    return std::abs(t.commanded_servo_deg(5) - 73.0) < 1e-6 &&
           (!measured || t.gripper_opening_mm() < 1.0);
  })) << "the pads never closed";

  auto wide = c->submit(gripper(120.0));
  EXPECT_EQ(wide.state(), v1::JOB_STATE_REJECTED);
  EXPECT_EQ(wide.error().code(), v1::INVALID_ARGUMENT) << wide.error().message();
  EXPECT_EQ(wide.error().field(), "gripper.opening_mm");
}

TEST_P(Gateway, AJointWaypointTrajectoryRunsThroughItsWaypointsToTheLast) {
  auto c = connect("joint-path");
  c->subscribe(50);
  const std::vector<std::pair<double, std::array<double, 6>>> waypoints{
      {0.0, {80, 100, 80, 95, 90, 73}},
      {0.5, {90, 110, 70, 100, 100, 60}},
      {1.0, {100, 100, 80, 90, 90, 50}}};
  v1::JobSpec spec;
  for (const auto& [time, servo] : waypoints) {
    v1::JointWaypoint* w = spec.mutable_trajectory()->add_joint_waypoints();
    w->set_time_s(time);
    for (double d : servo) w->add_servo_deg(d);
  }
  spec.mutable_trajectory()->set_speed_fraction(1.0);
  auto r = c->submit(spec);
  ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
  const v1::Job j = c->wait_job(r.job_id(), 10s);
  ASSERT_EQ(j.state(), v1::JOB_STATE_SUCCEEDED) << j.error().message();
  EXPECT_EQ(j.kind(), v1::JOB_KIND_TRAJECTORY);
  ASSERT_EQ(j.phases_size(), 2);
  EXPECT_EQ(j.phases(0), "approach");
  EXPECT_EQ(j.phases(1), "track");
  // The track takes the waypoints' 1 s; the approach (10 deg at full speed) a few frames more.
  EXPECT_GE(j.planned_duration_s(), 1.0);
  EXPECT_LE(j.planned_duration_s(), 1.3);
  std::vector<std::string> phases;
  for (const auto& e : c->job_events())
    if (e.job().job_id() == r.job_id() && e.job().state() == v1::JOB_STATE_RUNNING)
      phases.push_back(e.job().phase());
  EXPECT_EQ(phases, (std::vector<std::string>{"approach", "track"}));
  const auto& last = waypoints.back().second;
  const bool measured = c->welcome().capabilities().measured_joints();
  const auto end = telemetry_until(*c, [&](const v1::Telemetry& t) {
    for (int i = 0; i < 6; ++i) {
      if (std::abs(t.commanded_servo_deg(i) - last[i]) > 1e-6) return false;
      if (measured && i < 5 && std::abs(t.measured_servo_deg(i) - last[i]) > 1.0) return false;
    }
    return true;
  });
  EXPECT_TRUE(end) << "the arm never stood at the last waypoint; last: "
                   << (c->latest_telemetry() ? c->latest_telemetry()->DebugString() : "none");
}

// --- Telemetry, shutdown and pacing -------------------------------------------------------------

TEST_P(Gateway, ASubscriberAt20HzGetsBetween15And25FramesASecond) {
  auto c = connect("rate");
  c->subscribe(20);
  ASSERT_TRUE(c->next_telemetry(2s)) << "no telemetry at all";
  // Count what arrives in one second of wall clock, waiting for frames (never sleeping past).
  c->clear_telemetry();
  const std::uint64_t first = c->telemetry_count();
  const auto start = std::chrono::steady_clock::now(), end = start + 1s;
  for (auto now = start; now < end; now = std::chrono::steady_clock::now())
    c->next_telemetry(end - now);
  const std::uint64_t count = c->telemetry_count() - first;
  EXPECT_GE(count, 15u);
  EXPECT_LE(count, 25u);
  // A client that keeps up gets consecutive frame numbers.
  const auto frames = c->telemetry();
  for (std::size_t k = 1; k < frames.size(); ++k)
    EXPECT_EQ(frames[k].seq(), frames[k - 1].seq() + 1) << "frame " << k;
}

TEST_P(Gateway, AfterSigtermEndsTheJobTheCommandedPoseNoLongerChanges) {
  // The gateway sends telemetry for 20 ms after the job's end, before its goodbye: two frames at
  // 100 Hz. Three subscribers at three rates (three timers) see more of that window between them.
  // Each keeps its job events and telemetry as they arrive, in one sequence (its reader thread
  // calls both callbacks).
  struct Item {
    std::optional<v1::JobEvent> event;
    std::optional<v1::Telemetry> telemetry;
  };
  struct Seen {
    std::mutex mutex;
    std::vector<Item> stream;
  };
  const std::array<std::uint32_t, 3> rates{100, 97, 91};
  std::array<Seen, 3> seen;
  std::vector<std::unique_ptr<Client>> clients;
  for (std::size_t i = 0; i < rates.size(); ++i) {
    clients.push_back(connect("hold-" + std::to_string(i)));
    Seen& mine = seen[i];
    clients.back()->on_job_event([&mine](const v1::JobEvent& e) {
      std::lock_guard lock(mine.mutex);
      mine.stream.push_back({e, std::nullopt});
    });
    clients.back()->on_telemetry([&mine](const v1::Telemetry& t) {
      std::lock_guard lock(mine.mutex);
      mine.stream.push_back({std::nullopt, t});
    });
    clients.back()->subscribe(rates[i]);
  }
  Client& c = *clients.front();
  const double fraction = 0.02;  // M1 70 deg at 6 deg/s: 12 s of motion
  auto r = c.submit(joint_move({20, 60, 120, 60, 90, 73}, fraction));
  ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
  ASSERT_TRUE(telemetry_until(c, [&](const v1::Telemetry& t) {
    return t.job_id() == r.job_id() && t.job_progress() > 0.05;
  })) << "the job never got under way";
  EXPECT_EQ(gateway_->stop(SIGTERM), 0);
  for (auto& client : clients) {
    // Its reader has called back for everything it read once it is disconnected.
    ASSERT_TRUE(eventually([&] { return !client->connected(); })) << "connected after the exit";
    client->on_job_event({});
    client->on_telemetry({});
  }

  // Per client: the telemetry before and after the job's FAILED event.
  std::vector<v1::Telemetry> before, after;
  for (std::size_t i = 0; i < seen.size(); ++i) {
    std::vector<Item> stream;
    {
      std::lock_guard lock(seen[i].mutex);
      stream = seen[i].stream;
    }
    std::size_t ended = stream.size();
    for (std::size_t k = 0; k < stream.size() && ended == stream.size(); ++k) {
      if (stream[k].event && stream[k].event->job().job_id() == r.job_id() &&
          stream[k].event->job().state() == v1::JOB_STATE_FAILED)
        ended = k;
    }
    ASSERT_LT(ended, stream.size()) << "client " << i << " saw no FAILED event for the job";
    EXPECT_EQ(stream[ended].event->job().error().code(), v1::SHUTTING_DOWN);
    for (std::size_t k = 0; k < stream.size(); ++k) {
      if (!stream[k].telemetry) continue;
      if (k > ended) {
        after.push_back(*stream[k].telemetry);
      } else if (i == 0) {
        before.push_back(*stream[k].telemetry);
      }
    }
  }
  // Under way before: the commanded pose changed from frame to frame.
  ASSERT_GE(before.size(), 2u);
  EXPECT_NE(before[before.size() - 2].commanded_servo_deg(0), before.back().commanded_servo_deg(0))
      << "the arm was not moving when SIGTERM came";
  // Held after: every frame sent after the job's end shows one pose. A frame may still be built
  // from the state before the setpoint that was playing as the hold came took effect, so two
  // may differ by one setpoint of the move; at speed max a moving arm covers many setpoints in
  // the milliseconds between frames.
  RecordProperty("frames_after_the_end", std::to_string(after.size()));
  ASSERT_GE(after.size(), 2u) << "too few telemetry frames after the job ended to judge the hold";
  const double one_setpoint = fraction * c.welcome().limits().joints(0).max_speed_deg_s() *
                              c.welcome().limits().servo_frame_s();
  std::uint64_t first_ns = after.front().sent_unix_ns(), last_ns = first_ns;
  for (const auto& t : after) {
    first_ns = std::min(first_ns, t.sent_unix_ns());
    last_ns = std::max(last_ns, t.sent_unix_ns());
  }
  for (int i = 0; i < 6; ++i) {
    double lo = after.front().commanded_servo_deg(i), hi = lo;
    for (const auto& t : after) {
      lo = std::min(lo, t.commanded_servo_deg(i));
      hi = std::max(hi, t.commanded_servo_deg(i));
    }
    EXPECT_LE(hi - lo, one_setpoint + 1e-9)
        << "M" << i + 1 << " moved " << hi - lo << " deg over the " << after.size()
        << " frames sent in the " << static_cast<double>(last_ns - first_ns) * 1e-6
        << " ms after the job ended";
  }
  EXPECT_GT(std::abs(after.back().commanded_servo_deg(0) - 20.0), 1.0) << "the move ran to its end";
}

// The twin at pacing realtime (assets/config/twin.yaml) holds a job to the wall clock: its
// planned duration in sim seconds is its duration in wall seconds, within 0.8x..1.5x (the
// start, the settle on arrival and a loaded machine's scheduling).
TEST_P(Gateway, OnTheRealtimeConfigAJobTakesItsPlannedDurationInWallTime) {
  if (is_twin(GetParam())) {
    gateway_ = std::make_unique<GatewayProcess>(build_paths::gateway(),
                                                (assets_dir() / "config/twin.yaml").string());
  }  // any other backend is a real arm: wall time is its nature
  // When each job event arrives (the reader thread calls back as it reads).
  std::mutex mutex;
  std::vector<std::pair<v1::JobEvent, std::chrono::steady_clock::time_point>> arrivals;
  auto c = connect("wall-clock");
  c->on_job_event([&](const v1::JobEvent& e) {
    const auto now = std::chrono::steady_clock::now();
    std::lock_guard lock(mutex);
    arrivals.emplace_back(e, now);
  });
  // M1 70 deg at 20 % of its rated speed: about 1.2 s of motion.
  const auto submitted = std::chrono::steady_clock::now();
  auto r = c->submit(joint_move({20, 90, 90, 90, 90, 73}, 0.2));
  ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
  // The final event as the callback saw it (wait_job may return before the callback has run).
  std::optional<std::chrono::steady_clock::time_point> end;
  v1::Job j;
  eventually(
      [&] {
        std::lock_guard lock(mutex);
        for (const auto& [e, at] : arrivals) {
          if (e.job().job_id() == r.job_id() && is_final(e.job().state())) {
            end = at;
            j = e.job();
            return true;
          }
        }
        return false;
      },
      10s);
  c->on_job_event({});
  ASSERT_TRUE(end) << "the job did not end within 10 s";
  ASSERT_EQ(j.state(), v1::JOB_STATE_SUCCEEDED) << j.error().message();
  const double planned = j.planned_duration_s();
  ASSERT_GT(planned, 1.0);
  ASSERT_LT(planned, 1.5);
  const double wall = std::chrono::duration<double>(*end - submitted).count();
  RecordProperty("planned_s", std::to_string(planned));
  RecordProperty("wall_s", std::to_string(wall));
  EXPECT_GE(wall, 0.8 * planned) << "faster than the wall clock: planned " << planned << " s";
  EXPECT_LE(wall, 1.5 * planned) << "slower than the wall clock: planned " << planned << " s";
}

// --- A dropped object (the twin's test-slippery scene)
// --------------------------------------------

TEST_P(Gateway, APickOfABallTheGripperCannotHoldFailsSayingWhereItWasLost) {
  if (!connect("grasps?")->welcome().capabilities().grasp_state())
    GTEST_SKIP() << "the backend sees no grasps (Welcome.capabilities.grasp_state)";
  // The scene is the twin's: of the twin backend, or the one behind the Mega's emulator.
  const YAML::Node given = YAML::LoadFile(GetParam());
  const bool behind_emulator = !is_twin(GetParam());
  if (behind_emulator && !given["backend"]["mega"]["emulator"]["scene"])
    GTEST_SKIP() << "the config has no scene to replace";
  const std::string scene = (assets_dir() / "scenes/test-slippery.yaml").string();
  const std::string config = edited_config(GetParam(), "slippery", [&](YAML::Node& root) {
    if (behind_emulator)
      root["backend"]["mega"]["emulator"]["scene"] = scene;
    else
      root["backend"]["twin"]["scene"] = scene;
  });
  gateway_ = std::make_unique<GatewayProcess>(build_paths::gateway(), config);
  std::filesystem::remove(config);
  auto c = connect("slippery");
  ASSERT_TRUE(c->welcome().capabilities().grasp_state());
  c->subscribe(50);
  auto r = c->submit(pick_place(point(-130, -130, 20), point(-130, 130, 20), v1::OBJECT_KIND_BALL));
  ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
  const v1::Job j = c->wait_job(r.job_id(), 30s);
  ASSERT_EQ(j.state(), v1::JOB_STATE_FAILED) << "the slippery ball was carried to its place";
  const std::string& message = j.error().message();
  if (j.error().code() == v1::OBJECT_DROPPED) {
    // Lost after the lift: the message names the ball and the phase, the job's phase then.
    EXPECT_NE(message.find("ball"), std::string::npos) << message;
    EXPECT_NE(message.find("'" + j.phase() + "'"), std::string::npos)
        << "phase '" << j.phase() << "': " << message;
  } else {
    // Not held when the lift ends (this scene: never lifted at all): the grasp failed, and the
    // message says so where it was judged, once the gripper had closed and lifted.
    EXPECT_EQ(j.error().code(), v1::GRASP_FAILED) << message;
    EXPECT_NE(message.find("nothing grasped"), std::string::npos) << message;
    EXPECT_NE(message.find("closed at (-130.0, -130.0, 20.0) mm and lifted"), std::string::npos)
        << message;
    EXPECT_TRUE(j.phase() == "lift" || j.phase() == "transfer") << j.phase();
  }
  // And the ball is not at the place point.
  const auto t = fresh_telemetry(*c);
  ASSERT_TRUE(t);
  const auto* ball = object(*t, "ball");
  ASSERT_TRUE(ball);
  EXPECT_GT(std::hypot(ball->pose().x_mm() + 130.0, ball->pose().y_mm() - 130.0), 50.0);
}

// For scripts: `braccio info|jobs|job ID --json` print the API's own messages.
TEST_P(Gateway, TheCliPrintsInfoJobsAndAJobAsTheApisJson) {
  auto c = connect("json");
  const v1::Job done = c->wait_job(c->submit(home(0.5)).job_id(), 60s);
  ASSERT_EQ(done.state(), v1::JOB_STATE_SUCCEEDED) << done.error().message();
  const std::string cli =
      build_paths::cli().string() + " --port " + std::to_string(gateway_->port()) + " ";
  const auto [info_status, info] = run_command(cli + "info --json");
  ASSERT_EQ(info_status, 0) << info;
  const YAML::Node info_json = YAML::Load(info);  // JSON is YAML
  EXPECT_EQ(info_json["welcome"]["backend"].as<std::string>(),
            v1::BackendKind_Name(c->welcome().backend()));
  EXPECT_EQ(info_json["welcome"]["limits"]["joints"][1]["channel"].as<std::string>(), "M2");
  EXPECT_TRUE(info_json["telemetry"]["health"]["ok"].as<bool>());
  const auto [jobs_status, jobs] = run_command(cli + "jobs --all --json");
  ASSERT_EQ(jobs_status, 0) << jobs;
  const YAML::Node list = YAML::Load(jobs)["jobs"];
  ASSERT_TRUE(list.IsSequence()) << jobs;
  EXPECT_EQ(list[list.size() - 1]["state"].as<std::string>(), "JOB_STATE_SUCCEEDED");
  const std::string id = std::to_string(done.job_id());
  const auto [job_status, job] = run_command(cli + "job " + id + " --json");
  ASSERT_EQ(job_status, 0) << job;
  EXPECT_EQ(YAML::Load(job)["job_id"].as<std::string>(), id) << "uint64 is a string in JSON";
  const auto [text_status, text] = run_command(cli + "job " + id);
  EXPECT_EQ(text_status, 0) << text;
  EXPECT_EQ(text.rfind("job " + id + " HOME SUCCEEDED", 0), 0u) << text;
  const auto [missing_status, missing] = run_command(cli + "job 999999");
  EXPECT_EQ(missing_status, 1) << missing;
  EXPECT_NE(missing.find("JOB_NOT_FOUND"), std::string::npos) << missing;
}

// One arm's calibration (issue 23). The twin's arm is built with its servos off the URDF's
// zeros (the scene's arm.servo_offsets_deg, which the planner does not know), up to 8 degrees.
const std::map<std::string, double> kHiddenOffsetsDeg{{"M1", 8.0},  {"M2", -6.0}, {"M3", 7.0},
                                                      {"M4", -8.0}, {"M5", 3.0},  {"M6", -2.0}};

/// The default scene with the arm miscalibrated by kHiddenOffsetsDeg, in a temporary file.
class MiscalibratedScene {
 public:
  MiscalibratedScene()
      : path_((std::filesystem::temp_directory_path() /
               ("braccio-miscalibrated-" + std::to_string(getpid()) + ".yaml"))
                  .string()) {
    YAML::Node scene = YAML::LoadFile((assets_dir() / "scenes/default.yaml").string());
    for (const auto& [channel, deg] : kHiddenOffsetsDeg)
      scene["arm"]["servo_offsets_deg"][channel] = deg;
    std::ofstream(path_) << scene;
  }
  ~MiscalibratedScene() { std::filesystem::remove(path_); }
  MiscalibratedScene(const MiscalibratedScene&) = delete;
  MiscalibratedScene& operator=(const MiscalibratedScene&) = delete;

  /// `config` on this scene (the twin's, or the one behind the Mega's emulator), with
  /// arm.calibration set to `calibration` unless it is null.
  std::string config(const std::string& config, const YAML::Node& calibration) const {
    const bool behind_emulator = !is_twin(config);
    return edited_config(config, "calibrated", [&](YAML::Node& root) {
      if (behind_emulator)
        root["backend"]["mega"]["emulator"]["scene"] = path_;
      else
        root["backend"]["twin"]["scene"] = path_;
      if (!calibration.IsNull()) root["arm"]["calibration"] = calibration;
    });
  }

 private:
  std::string path_;
};

struct BallOutcome {
  v1::Job job;
  double miss_mm = 1e9;  // the ball's centre from the place point, in the table's plane
};

/// The lab report's ball task on `gateway`, and where the ball came to rest.
BallOutcome pick_place_ball(Client& c) {
  c.subscribe(20);
  auto r = c.submit(pick_place(point(-130, -130, 20), point(-130, 130, 20), v1::OBJECT_KIND_BALL));
  EXPECT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
  BallOutcome out;
  out.job = c.wait_job(r.job_id(), 120s);
  std::this_thread::sleep_for(300ms);  // the ball at rest
  const auto t = fresh_telemetry(c);
  const auto* ball = t ? object(*t, "ball") : nullptr;
  EXPECT_TRUE(ball);
  if (ball) out.miss_mm = std::hypot(ball->pose().x_mm() + 130.0, ball->pose().y_mm() - 130.0);
  return out;
}

// The same offsets as the gateway's arm.calibration put the ball back within 2 mm; on the Mega's
// emulator the firmware judges with them too (set_calibration at connect).
TEST_P(Gateway, TheArmsCalibrationInTheConfigPutsTheBallWhereTheMiscalibratedArmMissesIt) {
  if (!connect("sees?")->welcome().capabilities().object_poses())
    GTEST_SKIP() << "the backend cannot see where the ball ends";
  const MiscalibratedScene scene;
  const auto run = [&](bool calibrated) {
    YAML::Node calibration;
    if (calibrated) {
      for (const auto& [channel, deg] : kHiddenOffsetsDeg)
        calibration["servo_offsets_deg"][channel] = deg;
    }
    const std::string config = scene.config(GetParam(), calibration);
    gateway_ = std::make_unique<GatewayProcess>(build_paths::gateway(), config);
    std::filesystem::remove(config);
    return pick_place_ball(*connect(calibrated ? "calibrated" : "miscalibrated"));
  };
  const BallOutcome before = run(false);
  const BallOutcome after = run(true);
  std::printf(
      "the ball on an arm off by up to 8 degrees a servo: uncalibrated %s, %.1f mm from "
      "its place point; calibrated %s, %.1f mm\n",
      v1::JobState_Name(before.job.state()).c_str() + 10, before.miss_mm,
      v1::JobState_Name(after.job.state()).c_str() + 10, after.miss_mm);
  // Uncalibrated, the fingers close beside the ball (it is pushed, not held), or carry it off.
  if (before.job.state() == v1::JOB_STATE_FAILED) {
    EXPECT_EQ(before.job.error().code(), v1::GRASP_FAILED) << before.job.error().message();
  } else {
    EXPECT_EQ(before.job.state(), v1::JOB_STATE_SUCCEEDED) << before.job.error().message();
  }
  EXPECT_GT(before.miss_mm, 10.0) << "the miscalibration must show";
  EXPECT_EQ(after.job.state(), v1::JOB_STATE_SUCCEEDED) << after.job.error().message();
  EXPECT_LT(after.miss_mm, 2.0);
}

// `braccio calibrate` on the miscalibrated arm: the test is the user's eye. It knows where each
// of the twin's joints really has its zero (the scene's offsets, as an eye sees the upper arm
// upright) and steps each servo there as a user would, a degree at a time and then tenths; the
// CLI does not know them. The file it writes recovers every offset within 0.5 degree, and as
// the gateway's arm.calibration puts the ball within 2 mm of its place point.
TEST_P(Gateway, BraccioCalibrateRecoversTheHiddenOffsetsAndThenTheBallLandsWithinTwoMillimetres) {
  if (!connect("sees?")->welcome().capabilities().object_poses())
    GTEST_SKIP() << "the backend cannot see where the ball ends";
  const MiscalibratedScene scene;
  const std::string uncalibrated = scene.config(GetParam(), YAML::Node());
  gateway_ = std::make_unique<GatewayProcess>(build_paths::gateway(), uncalibrated);
  std::filesystem::remove(uncalibrated);
  std::string steps;
  for (const auto& [channel, deg] : kHiddenOffsetsDeg) {  // M1..M6, each from the URDF's zero
    const int tenths = static_cast<int>(std::lround(std::abs(deg) * 10.0));
    const char* sign = deg < 0 ? "-" : "+";
    for (int k = 0; k < tenths / 10; ++k) steps += std::string(sign) + "1 ";
    for (int k = 0; k < tenths % 10; ++k) steps += std::string(sign) + "0.1 ";
    steps += "ok\n";
  }
  const std::string file = (std::filesystem::temp_directory_path() /
                            ("braccio-calibration-" + std::to_string(getpid()) + ".yaml"))
                               .string();
  const auto [status, output] =
      run_command("printf '" + steps + "' | " + build_paths::cli().string() + " --port " +
                  std::to_string(gateway_->port()) + " calibrate --write " + file);
  ASSERT_EQ(status, 0) << output;
  EXPECT_NE(output.find("M2 shoulder: move it until the upper arm stands vertical"),
            std::string::npos)
      << output;
  EXPECT_NE(output.find("  M2   +0.00    -6.00    -6.00"), std::string::npos)
      << "the before/after table: " << output;
  const YAML::Node written = YAML::LoadFile(file);
  for (const auto& [channel, deg] : kHiddenOffsetsDeg)
    EXPECT_NEAR(written["servo_offsets_deg"][channel].as<double>(), deg, 0.5) << channel;

  const std::string calibrated = scene.config(GetParam(), YAML::Node(file));
  gateway_ = std::make_unique<GatewayProcess>(build_paths::gateway(), calibrated);
  std::filesystem::remove(calibrated);
  auto c = connect("calibrated");
  EXPECT_DOUBLE_EQ(c->welcome().limits().joints(1).servo_offset_deg(), -6.0);
  const BallOutcome ball = pick_place_ball(*c);
  std::filesystem::remove(file);
  EXPECT_EQ(ball.job.state(), v1::JOB_STATE_SUCCEEDED) << ball.job.error().message();
  EXPECT_LT(ball.miss_mm, 2.0);
  std::printf("after braccio calibrate: the ball %.1f mm from its place point\n", ball.miss_mm);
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

/// The suite's config with a small bound on pending events and a long grace.
std::string config_with_small_event_bound(const std::string& path) {
  return edited_config(path, "slow-consumer", [](YAML::Node& root) {
    root["limits"]["max_pending_events"] = 16;
    root["limits"]["slow_client_grace_s"] = 10.0;
    root["limits"]["max_frame_bytes"] = 2 << 20;
  });
}

}  // namespace

TEST_P(Gateway, ASubscriberThatStopsReadingIsDisconnectedAsASlowConsumerAndNobodyElseNotices) {
  const std::string config = config_with_small_event_bound(GetParam());
  gateway_ = std::make_unique<GatewayProcess>(build_paths::gateway(), config);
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
  struct Closer {
    int fd;
    ~Closer() { ::close(fd); }
  } closer{fd};
  ASSERT_EQ(::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a), 0);
  // Every write and read on it has a deadline (poll), so a gateway that stops reading or never
  // closes fails the test here, with a message, rather than at CTest's timeout.
  auto send_all = [&](const std::string& bytes) {
    const auto deadline = std::chrono::steady_clock::now() + 10s;
    std::size_t off = 0;
    while (off < bytes.size()) {
      ASSERT_TRUE(wait_ready(fd, POLLOUT, deadline))
          << "the gateway took no more of the stalled client's requests for 10 s (" << off << " of "
          << bytes.size() << " bytes sent)";
      const ssize_t n =
          ::send(fd, bytes.data() + off, bytes.size() - off, MSG_NOSIGNAL | MSG_DONTWAIT);
      if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR)) continue;
      ASSERT_GT(n, 0) << std::strerror(errno);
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
  // Within a deadline for the whole drain (the grace is 10 s), not per read.
  const auto deadline = std::chrono::steady_clock::now() + 15s;
  gateway::WireFrameDecoder decoder(64u << 20);
  std::optional<v1::Error> goodbye;
  std::size_t pongs = 0, events = 0;
  bool eof = false;
  std::array<char, 65536> buf;
  while (!eof) {
    if (!wait_ready(fd, POLLIN, deadline)) {
      ADD_FAILURE() << "the stalled client's stream did not end within 15 s of reading again "
                       "(pongs "
                    << pongs << ", events " << events << ", goodbye "
                    << (goodbye ? "received" : "not received") << ")";
      break;
    }
    const ssize_t n = ::recv(fd, buf.data(), buf.size(), MSG_DONTWAIT);
    if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR)) continue;
    if (n <= 0) {
      eof = n == 0 || errno == ECONNRESET;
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

// ---------------------------------------------------------------------------------------------
// What a client needs from api.proto alone (issue 12): Welcome's pacing factor and the scene's
// objects, an unreachable trajectory named by its segment or its waypoint, and a half-sent frame
// timed out after limits.frame_timeout_s.

TEST_P(Gateway, WelcomeTellsThePacingFactorAndTheScenesObjectsWithTheirPickHeights) {
  if (!is_twin(GetParam())) GTEST_SKIP() << "only the twin has a pacing and a scene";
  for (const auto& [pacing_name, factor] :
       {std::pair<std::string, double>{"max", 0.0}, {"realtime", 1.0}, {"2.5", 2.5}}) {
    const std::string pacing = pacing_name;  // clang 14 cannot capture a structured binding
    const std::string config = edited_config(GetParam(), "pacing", [&](YAML::Node& root) {
      root["backend"]["twin"]["pacing"] = pacing;
    });
    gateway_ = std::make_unique<GatewayProcess>(build_paths::gateway(), config);
    std::filesystem::remove(config);
    auto c = connect("welcome");
    EXPECT_DOUBLE_EQ(c->welcome().pacing_factor(), factor) << "pacing " << pacing;
  }
  auto c = connect("objects");
  const v1::Welcome& w = c->welcome();
  ASSERT_EQ(w.scene_objects_size(), 2);
  ASSERT_EQ(w.objects_size(), 2);
  const v1::SceneObject& ball = w.scene_objects(0);
  const v1::SceneObject& box = w.scene_objects(1);
  EXPECT_EQ(ball.name(), "ball");
  EXPECT_EQ(w.objects(0), "ball");
  EXPECT_EQ(ball.kind(), v1::OBJECT_KIND_BALL);
  EXPECT_NEAR(ball.size_x_mm(), 40.0, 1e-9);
  EXPECT_NEAR(ball.size_z_mm(), 40.0, 1e-9);
  EXPECT_NEAR(ball.pose().x_mm(), -130.0, 1e-9);
  EXPECT_NEAR(ball.pose().y_mm(), -130.0, 1e-9);
  EXPECT_NEAR(ball.pose().z_mm(), 20.0, 1e-9);
  EXPECT_NEAR(ball.pick_z_mm(), 20.0, 1e-9);  // its centre
  EXPECT_EQ(box.name(), "box");
  EXPECT_EQ(box.kind(), v1::OBJECT_KIND_BOX);
  EXPECT_NEAR(box.size_y_mm(), 30.0, 1e-9);
  EXPECT_NEAR(box.pose().x_mm(), 160.0, 1e-9);
  EXPECT_NEAR(box.pose().z_mm(), 15.0, 1e-9);
  EXPECT_NEAR(2.0 * std::atan2(box.pose().qz(), box.pose().qw()) * 180.0 / M_PI, -51.34, 1e-9);
  EXPECT_NEAR(box.pick_z_mm(), 20.0, 1e-9);  // 5 mm above its centre
  // The heights Welcome gives are the ones a pick and place succeeds with (the box, tilted
  // hand and all: the lab report's second pick point).
  auto r = c->submit(pick_place(point(box.pose().x_mm(), box.pose().y_mm(), box.pick_z_mm()),
                                point(200, 60, box.pick_z_mm()), v1::OBJECT_KIND_BOX));
  ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
  EXPECT_EQ(c->wait_job(r.job_id(), 60s).state(), v1::JOB_STATE_SUCCEEDED);
}

TEST_P(Gateway, AnUnreachableTrajectoryNamesTheSegmentItsFaultLiesOnOrTheWaypointAtFault) {
  auto c = connect("segments");
  {  // waypoints[1] is 429 mm from the base's foot: the path leaves the workspace before it.
    v1::JobSpec spec;
    *spec.mutable_trajectory()->add_waypoints() = point(150, 0, 150);
    *spec.mutable_trajectory()->add_waypoints() = point(380, 0, 200);
    *spec.mutable_trajectory()->add_waypoints() = point(150, 60, 150);
    const auto r = c->submit(spec);
    ASSERT_EQ(r.state(), v1::JOB_STATE_REJECTED);
    EXPECT_EQ(r.error().code(), v1::OUTSIDE_WORKSPACE) << r.error().message();
    EXPECT_EQ(r.error().field(), "trajectory.waypoints[0..1]") << r.error().message();
    EXPECT_NE(r.error().message().find("the path between waypoints[0] and waypoints[1], at ("),
              std::string::npos)
        << r.error().message();
  }
  {  // The first waypoint itself: in the workspace, but no pose reaches it (see the pick test).
    v1::JobSpec spec;
    *spec.mutable_trajectory()->add_waypoints() = point(121, 0, 10);
    *spec.mutable_trajectory()->add_waypoints() = point(150, 60, 150);
    const auto r = c->submit(spec);
    ASSERT_EQ(r.state(), v1::JOB_STATE_REJECTED);
    EXPECT_EQ(r.error().code(), v1::UNREACHABLE) << r.error().message();
    EXPECT_EQ(r.error().field(), "trajectory.waypoints[0]") << r.error().message();
    EXPECT_NE(r.error().message().find("waypoints[0] at (121.0, 0.0, 10.0) mm"), std::string::npos)
        << r.error().message();
    EXPECT_EQ(r.error().message().find("between"), std::string::npos) << r.error().message();
  }
}

TEST_P(Gateway, AHalfSentFrameIsTimedOutAfterTheFrameTimeoutAndOnlyThatSessionEnds) {
  const std::string config = edited_config(GetParam(), "frame-timeout", [](YAML::Node& root) {
    root["limits"]["frame_timeout_s"] = 0.5;
  });
  gateway_ = std::make_unique<GatewayProcess>(build_paths::gateway(), config);
  std::filesystem::remove(config);
  auto bystander = connect("bystander");
  RawConnection raw(gateway_->port());
  raw.hello("half");
  auto w = raw.receive();
  ASSERT_TRUE(w && w->has_welcome());
  EXPECT_DOUBLE_EQ(w->welcome().limits().frame_timeout_s(), 0.5);
  const auto sent = std::chrono::steady_clock::now();
  raw.send_bytes(std::string(1, '\x0a') + "abc");  // 10 bytes announced, 3 sent, socket left open
  auto bye = raw.receive(3000ms);
  const double waited =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - sent).count();
  ASSERT_TRUE(bye && bye->has_goodbye());
  EXPECT_EQ(bye->goodbye().reason().code(), v1::MALFORMED_FRAME);
  EXPECT_NE(bye->goodbye().reason().message().find("half-sent"), std::string::npos)
      << bye->goodbye().reason().message();
  EXPECT_GE(waited, 0.45);
  EXPECT_LT(waited, 2.0);
  EXPECT_TRUE(raw.closed_by_peer());
  EXPECT_NO_THROW(bystander->ping("still here"));
}
