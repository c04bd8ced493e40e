// Preflight: the Mega backend's dry run on a twin copy of the cell (MegaBackend::dry_run,
// CellTwin), and the job engine refusing what fails it. The real Bullet twin, the real planner;
// the live arm is a FakeBackend that can dry-run on a real MegaBackend's cell.

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <fstream>
#include <functional>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "braccio/backends/mega/mega_backend.hpp"
#include "braccio/common/build_paths.hpp"
#include "braccio/jobs/job_engine.hpp"
#include "braccio/jobs/job_store.hpp"
#include "braccio/model/floor_guard.hpp"
#include "braccio/model/forward_kinematics.hpp"
#include "braccio/model/inverse_kinematics.hpp"
#include "braccio/model/servo_calibration.hpp"
#include "braccio/planning/planner.hpp"
#include "fake_backend.hpp"
#include "job_engine_rig.hpp"

namespace braccio::gateway {
namespace {

// The arm and its planner (default_arm.hpp), the rig and the fake backend.
using namespace test_support;

static_assert(MegaBackend::kServoFrameS == test_support::kServoFrameS,
              "the planner plans for the Mega's frame");

// A board nobody opens: dry_run needs no link.
MegaBackendConfig board(bool preflight = true) {
  MegaBackendConfig c;
  c.device = "/dev/braccio-no-such-port";
  c.preflight = preflight;
  return c;
}

DryRunRequest dry_run_of(const Plan& plan, const model::ServoDegrees& start,
                         std::vector<SceneObject> objects) {
  DryRunRequest d;
  d.start = start;
  std::uint64_t seq = 1;
  for (const model::ServoDegrees& f : plan.frames) d.setpoints.push_back({seq++, f});
  d.objects = std::move(objects);
  return d;
}

SceneObject ball_at(double x_m, double y_m) {
  SceneObject o;
  o.name = "ball";
  o.shape = SceneObject::Shape::kSphere;
  o.X_WO.translation() = Eigen::Vector3d(x_m, y_m, 0.0);
  return o;
}

const ObjectReport* find(const BackendState& s, const std::string& name) {
  for (const ObjectReport& o : s.objects) {
    if (o.name == name) return &o;
  }
  return nullptr;
}

// Setpoints from home straight (in servo degrees) to `to`, over 2 s.
std::vector<Setpoint> straight_to(const model::ServoDegrees& to) {
  const model::ServoDegrees from = home();
  std::vector<Setpoint> out;
  constexpr int kFrames = 100;
  for (int k = 1; k <= kFrames; ++k) {
    model::ServoDegrees s{};
    for (std::size_t i = 0; i < s.size(); ++i)
      s[i] = from[i] + (to[i] - from[i]) * static_cast<double>(k) / kFrames;
    out.push_back({static_cast<std::uint64_t>(k), s});
  }
  return out;
}

// To a pose whose hand is 15 mm under the table top.
std::vector<Setpoint> into_the_table() {
  model::IkRequest ik;
  ik.p_WG = {0.0, 0.200, -0.015};
  ik.check_floor = false;
  ik.check_workspace = false;
  const auto q = model::solve_ik(arm(), ik);
  EXPECT_TRUE(q) << q.error().message;
  EXPECT_TRUE(model::check_floor(arm(), q->q)) << "the target is not under the table";
  return straight_to(model::joints_to_servo(arm(), q->q));
}

TEST(MegaPreflight, ABallPickPlaceHoldsTheBallThroughTheCarryAndPutsItAtThePlacePoint) {
  MegaBackend mega(arm(), board());
  ASSERT_TRUE(mega.capabilities().preflight);
  const auto plan = planner().pick_place(ball_pick_request(), home(), std::nullopt);
  ASSERT_TRUE(plan) << plan.error().message;
  ASSERT_TRUE(plan->grasp);
  const DryRunRequest request = dry_run_of(*plan, home(), {ball_at(-0.130, -0.130)});
  const auto states = mega.dry_run(request);
  ASSERT_TRUE(states);
  ASSERT_EQ(states->size(), plan->frames.size() + 25u);  // one per setpoint, then the settling
  for (std::size_t k = 0; k < states->size(); ++k) {
    const BackendState& s = (*states)[k];
    ASSERT_TRUE(s.healthy) << "frame " << k << ": " << s.fault;
    ASSERT_TRUE(s.measured);
    const ObjectReport* ball = find(s, "ball");
    ASSERT_NE(ball, nullptr) << "frame " << k;
    const int i = static_cast<int>(k);
    if (i >= plan->grasp->held_from && i < plan->grasp->held_until) {
      EXPECT_EQ(ball->grasp, ObjectGrasp::kHeld)
          << "frame " << k << " (" << plan->phases[plan->phase_at(i)].name << ")";
    }
  }
  EXPECT_EQ(states->back().executed_seq, request.setpoints.back().seq);
  // At the end, the gripper open and away: the ball rests at the place point.
  const ObjectReport* ball = find(states->back(), "ball");
  const Eigen::Vector3d p = ball->X_WO.translation();
  EXPECT_LT(std::hypot(p.x() + 0.130, p.y() - 0.130), 0.005) << p.transpose();
  EXPECT_NEAR(p.z(), 0.020, 0.002);
  EXPECT_NE(ball->grasp, ObjectGrasp::kHeld);
}

TEST(MegaPreflight, APick30MillimetresTooHighGraspsNothing) {
  MegaBackend mega(arm(), board());
  const auto plan = planner().pick_place(ball_pick_request(0.050), home(), std::nullopt);
  ASSERT_TRUE(plan) << plan.error().message;
  const auto states = mega.dry_run(dry_run_of(*plan, home(), {ball_at(-0.130, -0.130)}));
  ASSERT_TRUE(states);
  for (std::size_t k = 0; k < states->size(); ++k) {
    const ObjectReport* ball = find((*states)[k], "ball");
    ASSERT_NE(ball, nullptr);
    EXPECT_NE(ball->grasp, ObjectGrasp::kHeld) << "frame " << k;
  }
  // It stayed where it was put, resting on the table.
  const Eigen::Vector3d p = find(states->back(), "ball")->X_WO.translation();
  EXPECT_LT(std::hypot(p.x() + 0.130, p.y() + 0.130), 0.010) << p.transpose();
}

TEST(MegaPreflight, SetpointsIntoTheTableGiveAStateNamingTheLink) {
  MegaBackend mega(arm(), board());
  DryRunRequest request;
  request.start = home();
  request.setpoints = into_the_table();
  const auto states = mega.dry_run(request);
  ASSERT_TRUE(states);
  std::size_t k = 0;
  while (k < states->size() && (*states)[k].healthy) ++k;
  ASSERT_LT(k, request.setpoints.size()) << "no state says the arm went into the table";
  const BackendState* faulted = &(*states)[k];
  // The firmware refuses it too: the twin's state names the link its floor guard names.
  const auto q = model::servo_to_joints(arm(), request.setpoints[k].servo_deg);
  ASSERT_TRUE(q) << q.error();
  const auto violation = model::check_floor(arm(), *q);
  ASSERT_TRUE(violation) << "frame " << k << ": " << faulted->fault;
  const std::string& link = arm().links()[static_cast<std::size_t>(violation->link)].name;
  EXPECT_NE(faulted->fault.find(link), std::string::npos) << faulted->fault;
  EXPECT_NE(faulted->fault.find("table"), std::string::npos) << faulted->fault;
}

// With a floor guard that lets the servos be commanded 200 mm under the table top (the URDF
// edited), nothing refuses the setpoints: the twin's table stops the arm, and the dry run says
// which link is on it.
TEST(MegaPreflight, ALinkPressedOnTheTableIsNamedWhenNoFloorGuardRefusesTheSetpoints) {
  std::ifstream in(braccio::build_paths::urdf());
  std::stringstream text;
  text << in.rdbuf();
  std::string urdf = text.str();
  const std::string guard = R"(table_z="0.0" margin="0.003")";
  const auto at = urdf.find(guard);
  ASSERT_NE(at, std::string::npos);
  urdf.replace(at, guard.size(), R"(table_z="-0.2" margin="0.0")");
  const model::ArmModel lax = model::ArmModel::parse(urdf, "braccio.urdf, floor guard lowered");
  MegaBackend mega(lax, board());
  DryRunRequest request;
  request.start = home();
  // Leaning far forward, the elbow and the wrist bent down: the wrist 33 mm under the top, the
  // fingers 13 mm above it.
  const model::ServoDegrees target{90, 15, 0, 180, 90, 73};
  request.setpoints = straight_to(target);
  // A ball beside the hand's way down (60 mm across the arm's plane), so that the physics runs (not
  // the kinematic shortcut).
  const Eigen::Vector3d p_WG =
      model::gripper_centre_pose(lax, *model::servo_to_joints(lax, target)).translation();
  const Eigen::Vector3d aside =
      0.06 * Eigen::Vector3d::UnitZ().cross(Eigen::Vector3d(p_WG.x(), p_WG.y(), 0.0)).normalized();
  request.objects = {ball_at(p_WG.x() + aside.x(), p_WG.y() + aside.y())};
  const auto states = mega.dry_run(request);
  ASSERT_TRUE(states);
  const BackendState* faulted = nullptr;
  bool stepped = false;  // the physics lags the command somewhere; the kinematics never
  for (const BackendState& s : *states) {
    EXPECT_TRUE(s.refusal.empty()) << s.refusal;
    if (!s.healthy && !faulted) faulted = &s;
    for (int i = 0; i < model::kArmJointCount; ++i)
      stepped = stepped || std::abs((*s.measured)[i] - s.commanded[i]) > 1e-6;
  }
  EXPECT_TRUE(stepped) << "the physics did not run";
  ASSERT_NE(faulted, nullptr) << "no state says a link is on the table";
  bool names_a_link = false;
  for (const model::Link& l : lax.links())
    names_a_link = names_a_link || faulted->fault.find("the " + l.name + " ") != std::string::npos;
  EXPECT_TRUE(names_a_link) << faulted->fault;
  EXPECT_NE(faulted->fault.find("table"), std::string::npos) << faulted->fault;
}

// Far from every object (a move of the base with the arm upright), nothing can touch one: the
// run is judged on the kinematics, the arm at its command, the objects where they rest.
TEST(MegaPreflight, ARunClearOfTheObjectsIsJudgedWithoutStepping) {
  MegaBackend mega(arm(), board());
  DryRunRequest request;
  request.start = home();
  request.setpoints = straight_to({0, 90, 90, 90, 90, 73});
  request.objects = {ball_at(-0.130, -0.130)};
  const auto states = mega.dry_run(request);
  ASSERT_TRUE(states);
  ASSERT_EQ(states->size(), request.setpoints.size() + 25u);
  for (std::size_t k = 0; k < states->size(); ++k) {
    const BackendState& s = (*states)[k];
    ASSERT_TRUE(s.healthy) << s.fault;
    EXPECT_EQ(*s.measured, s.commanded) << "frame " << k;
    const ObjectReport* ball = find(s, "ball");
    ASSERT_NE(ball, nullptr);
    EXPECT_EQ(ball->grasp, ObjectGrasp::kFree);
    EXPECT_NEAR(ball->X_WO.translation().z(), 0.020, 1e-9);
  }
  EXPECT_EQ(states->back().commanded, request.setpoints.back().servo_deg);
  EXPECT_EQ(states->back().executed_seq, request.setpoints.back().seq);
}

TEST(MegaPreflight, OffThereIsNoDryRun) {
  MegaBackend mega(arm(), board(false));
  EXPECT_FALSE(mega.capabilities().preflight);
  EXPECT_FALSE(mega.dry_run(DryRunRequest{}));
}

// --- The engine --------------------------------------------------------------------------

// The live arm a FakeBackend (stepped by the test), its dry runs on a real MegaBackend's cell.
class ArmWithCell final : public Backend {
 public:
  ArmWithCell(FakeBackend& live, const MegaBackend& cell) : live_(live), cell_(cell) {}
  BackendKind kind() const override { return BackendKind::kMega; }
  std::string description() const override { return "fake arm, mega cell"; }
  BackendCapabilities capabilities() const override {
    BackendCapabilities c = live_.capabilities();
    c.preflight = cell_.capabilities().preflight;
    return c;
  }
  double servo_frame_s() const override { return live_.servo_frame_s(); }
  void start(StateCallback on_state) override { live_.start(std::move(on_state)); }
  void stop() override { live_.stop(); }
  void push(const std::vector<Setpoint>& setpoints) override { live_.push(setpoints); }
  void hold() override { live_.hold(); }
  std::size_t queued() const override { return live_.queued(); }
  model::ServoDegrees last_commanded() const override { return live_.last_commanded(); }
  BackendState latest() const override { return live_.latest(); }
  std::optional<std::vector<BackendState>> dry_run(const DryRunRequest& request) const override {
    ++dry_runs;
    return cell_.dry_run(request);
  }
  mutable std::atomic<int> dry_runs{0};

 private:
  FakeBackend& live_;
  const MegaBackend& cell_;
};

struct EngineRigParts {
  explicit EngineRigParts(bool preflight)
      : live({}, home(), BackendKind::kMega),
        mega(arm(), board(preflight)),
        backend(live, mega),
        store(100) {}
  FakeBackend live;
  MegaBackend mega;
  ArmWithCell backend;
  InMemoryJobStore store;
};

// The engine on the fake arm whose dry runs are the Mega's; a plan and its dry run within 30 s.
struct EngineRig : EngineRigParts, JobEngineRig {
  explicit EngineRig(bool preflight)
      : EngineRigParts(preflight), JobEngineRig(live, backend, store) {
    plan_timeout = std::chrono::seconds(30);
  }
};

TEST(JobEnginePreflight, APickTooHighIsRejectedAsPreflightFailedNamingThePhaseAndNothingMoves) {
  EngineRig rig(true);
  const v1::SubmitJobReply r = rig.submit_reply(ball_pick_place_spec(-130, -130, 50));
  EXPECT_EQ(r.state(), v1::JOB_STATE_REJECTED);
  EXPECT_EQ(r.error().code(), v1::PREFLIGHT_FAILED) << r.error().message();
  const std::string& m = r.error().message();
  EXPECT_EQ(m.rfind("preflight on the twin: nothing grasped", 0), 0u) << m;
  // Judged where the lift ends, as on a live twin.
  EXPECT_TRUE(m.find("(phase lift, t = ") != std::string::npos ||
              m.find("(phase transfer, t = ") != std::string::npos)
      << m;
  EXPECT_EQ(m.back(), ')') << m;
  EXPECT_NE(m.find(" s)"), std::string::npos) << m;
  EXPECT_EQ(rig.backend.dry_runs.load(), 1);
  EXPECT_TRUE(rig.live.pushed().empty());
  EXPECT_TRUE(rig.events.empty());
  EXPECT_EQ(rig.engine.queued(), 0u);
  EXPECT_EQ(rig.engine.running(), nullptr);
}

TEST(JobEnginePreflight, AGoodPickIsAcceptedAfterItsDryRun) {
  EngineRig rig(true);
  const v1::SubmitJobReply r = rig.submit_reply(ball_pick_place_spec(-130, -130, 20));
  EXPECT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
  EXPECT_EQ(rig.backend.dry_runs.load(), 1);
  EXPECT_FALSE(rig.live.pushed().empty());
}

TEST(JobEnginePreflight, WithPreflightOffTheSamePickIsAccepted) {
  EngineRig rig(false);
  const v1::SubmitJobReply r = rig.submit_reply(ball_pick_place_spec(-130, -130, 50));
  EXPECT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
  EXPECT_EQ(rig.backend.dry_runs.load(), 0);
  EXPECT_FALSE(rig.live.pushed().empty());
}

// The journal keeps a shadow twin's objects as predicted, never as seen.
TEST(JobEnginePreflight, APredictedObjectIsJournalledAsPredicted) {
  EngineRig rig(false);
  ObjectReport ball;
  ball.name = "ball";
  ball.X_WO.translation() = Eigen::Vector3d(-0.130, 0.130, 0.020);
  ball.predicted = true;
  rig.live.set_objects({ball});
  v1::JobSpec spec;
  for (double d : {80.0, 95.0, 85.0, 95.0, 90.0, 60.0}) spec.mutable_joint_move()->add_servo_deg(d);
  const v1::SubmitJobReply r = rig.submit_reply(spec);
  ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
  for (int i = 0; i < 2000 && rig.engine.running(); ++i) rig.step();
  const auto record = rig.store.record(r.job_id());
  ASSERT_TRUE(record);
  ASSERT_EQ(record->job.state(), v1::JOB_STATE_SUCCEEDED);
  ASSERT_EQ(record->job.final_objects_size(), 1);
  EXPECT_TRUE(record->job.final_objects(0).predicted());
}

}  // namespace
}  // namespace braccio::gateway
