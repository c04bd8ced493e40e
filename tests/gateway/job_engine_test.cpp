#include "braccio/jobs/job_engine.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "braccio/jobs/job_store.hpp"
#include "braccio/model/servo_calibration.hpp"
#include "braccio/planning/planner.hpp"
#include "fake_backend.hpp"
#include "job_engine_rig.hpp"
#include "time_scale.hpp"

namespace braccio::gateway {
namespace {

// The arm and its planner (default_arm.hpp), the rig and the fake backend.
using namespace test_support;
using Event = JobEngineRig::Event;

constexpr BackendCapabilities kAllCaps{
    .measured_joints = true, .object_poses = true, .grasp_state = true, .gripper_pose = true};
constexpr BackendCapabilities kNoCaps{};  // the Mega's

const model::ServoDegrees kTargetA{60.0, 80.0, 110.0, 100.0, 90.0, 40.0};
const model::ServoDegrees kTargetB{120.0, 100.0, 80.0, 80.0, 60.0, 60.0};

v1::JobSpec joint_move(const model::ServoDegrees& target, double speed_fraction = 0.3) {
  v1::JobSpec spec;
  for (double d : target) spec.mutable_joint_move()->add_servo_deg(d);
  spec.mutable_joint_move()->set_speed_fraction(speed_fraction);
  return spec;
}

Plan joint_move_plan(const model::ServoDegrees& target, const model::ServoDegrees& start,
                     double speed_fraction = 0.3) {
  auto plan = planner().joint_move(JointMoveRequest{target, speed_fraction}, start);
  EXPECT_TRUE(plan) << plan.error().message;
  return *plan;
}

Plan pick_place_plan(const model::ServoDegrees& start) {
  auto plan = planner().pick_place(ball_pick_request(), start, std::nullopt);
  EXPECT_TRUE(plan) << plan.error().message;
  return *plan;
}

ObjectReport ball(ObjectGrasp grasp) {
  ObjectReport o;
  o.name = "ball";
  o.X_WO.translation() = Eigen::Vector3d(-0.130, -0.130, 0.020);
  o.grasp = grasp;
  return o;
}

struct RigParts {
  FakeBackend backend;
  InMemoryJobStore store;
};

// The engine on a fake backend with the capabilities given, the jobs in memory.
class Rig : public RigParts, public JobEngineRig {
 public:
  explicit Rig(BackendCapabilities caps = kAllCaps, std::uint32_t max_queue_depth = 16,
               std::size_t history = 100,
               double max_planning_s = braccio::testing::scaled_seconds(5.0))
      : RigParts{FakeBackend(caps, home()), InMemoryJobStore(history)},
        JobEngineRig(backend, store, JobEngine::Options{max_queue_depth, max_planning_s}) {}
};

using States = std::vector<v1::JobState>;

void expect_near(const model::ServoDegrees& a, const model::ServoDegrees& b) {
  for (std::size_t i = 0; i < a.size(); ++i) EXPECT_NEAR(a[i], b[i], 1e-9) << "M" << i + 1;
}

// --- Lifecycle ----------------------------------------------------------------------------

TEST(JobEngine, AJointMoveIsQueuedRunsAndSucceeds) {
  Rig rig;
  const Plan plan = joint_move_plan(kTargetA, home());
  ASSERT_GT(plan.frames.size(), 10u);

  const v1::SubmitJobReply reply = rig.submit_reply(joint_move(kTargetA));
  ASSERT_EQ(reply.state(), v1::JOB_STATE_QUEUED) << reply.error().message();
  const std::uint64_t id = reply.job_id();
  ASSERT_GT(id, 0u);
  // Queued, then at once running (nothing before it).
  ASSERT_EQ(rig.events.size(), 2u);
  EXPECT_EQ(rig.events[0].job.state(), v1::JOB_STATE_QUEUED);
  EXPECT_EQ(rig.events[1].job.state(), v1::JOB_STATE_RUNNING);
  for (const Event& e : rig.events) {
    EXPECT_EQ(e.session, 7u);
    EXPECT_EQ(e.job.job_id(), id);
    EXPECT_EQ(e.job.kind(), v1::JOB_KIND_JOINT_MOVE);
    EXPECT_EQ(e.job.submitted_by(), "alice");
  }
  const v1::Job& running = rig.events[1].job;
  EXPECT_EQ(running.phase(), "move");
  EXPECT_EQ(running.phase_index(), 0u);
  EXPECT_EQ(running.phase_count(), 1u);
  ASSERT_EQ(running.phases_size(), 1);
  EXPECT_EQ(running.phases(0), "move");
  EXPECT_NEAR(running.planned_duration_s(), plan.duration_s(), 1e-9);
  ASSERT_NE(rig.engine.running(), nullptr);
  EXPECT_EQ(rig.engine.running()->job_id(), id);

  // The whole motion is pushed at once: exactly the plan's setpoints, seq 1, 2, ...
  ASSERT_EQ(rig.backend.pushed().size(), plan.frames.size());
  for (std::size_t i = 0; i < plan.frames.size(); ++i) {
    EXPECT_EQ(rig.backend.pushed()[i].seq, i + 1);
    expect_near(rig.backend.pushed()[i].servo_deg, plan.frames[i]);
  }

  // Progress grows with every setpoint played; the job ends with the last one.
  double progress = 0.0;
  for (std::size_t i = 0; i + 1 < plan.frames.size(); ++i) {
    rig.step();
    const v1::Job j = rig.job(id);
    ASSERT_EQ(j.state(), v1::JOB_STATE_RUNNING) << "frame " << i;
    EXPECT_GT(j.progress(), progress);
    EXPECT_LT(j.progress(), 1.0);
    progress = j.progress();
  }
  rig.step();
  const v1::Job done = rig.job(id);
  EXPECT_EQ(done.state(), v1::JOB_STATE_SUCCEEDED);
  EXPECT_DOUBLE_EQ(done.progress(), 1.0);
  EXPECT_FALSE(done.has_error());
  EXPECT_EQ(rig.engine.running(), nullptr);
  EXPECT_EQ(rig.states_of(id),
            (States{v1::JOB_STATE_QUEUED, v1::JOB_STATE_RUNNING, v1::JOB_STATE_SUCCEEDED}));
  EXPECT_EQ(rig.events.back().job.state(), v1::JOB_STATE_SUCCEEDED);
  EXPECT_DOUBLE_EQ(rig.events.back().job.progress(), 1.0);
  EXPECT_GT(done.finished_s(), done.started_s());
  EXPECT_EQ(rig.backend.played().size(), plan.frames.size());
  expect_near(rig.backend.last_commanded(), kTargetA);
  EXPECT_EQ(rig.backend.holds(), 0);

  // The next job gets a higher id and starts from where this one left the arm.
  const std::uint64_t next = rig.submit(joint_move(kTargetB));
  EXPECT_GT(next, id);
  const Plan from_a = joint_move_plan(kTargetB, kTargetA);
  EXPECT_EQ(rig.backend.pushed().size(), plan.frames.size() + from_a.frames.size());
  EXPECT_EQ(rig.backend.pushed()[plan.frames.size()].seq, plan.frames.size() + 1);
  rig.run_until_idle();
  EXPECT_EQ(rig.state(next), v1::JOB_STATE_SUCCEEDED);
  expect_near(rig.backend.last_commanded(), kTargetB);
}

TEST(JobEngine, JobsRunOneAtATimeInSubmissionOrder) {
  Rig rig;
  const std::uint64_t a = rig.submit(joint_move(kTargetA));
  const std::uint64_t b = rig.submit(joint_move(kTargetB));
  const std::uint64_t c = rig.submit(joint_move(kTargetA));
  EXPECT_LT(a, b);
  EXPECT_LT(b, c);
  EXPECT_EQ(rig.state(a), v1::JOB_STATE_RUNNING);
  EXPECT_EQ(rig.state(b), v1::JOB_STATE_QUEUED);
  EXPECT_EQ(rig.state(c), v1::JOB_STATE_QUEUED);
  EXPECT_EQ(rig.engine.queued(), 2u);
  // Only the running job's motion is on the backend.
  EXPECT_EQ(rig.backend.queued(), joint_move_plan(kTargetA, home()).frames.size());
  rig.run_until_idle();
  for (std::uint64_t id : {a, b, c}) EXPECT_EQ(rig.state(id), v1::JOB_STATE_SUCCEEDED) << id;
  // Each started after the one before had ended.
  std::vector<std::uint64_t> order;
  for (const Event& e : rig.events) {
    if (e.job.state() == v1::JOB_STATE_RUNNING && (order.empty() || order.back() != e.job.job_id()))
      order.push_back(e.job.job_id());
  }
  EXPECT_EQ(order, (std::vector<std::uint64_t>{a, b, c}));
  expect_near(rig.backend.last_commanded(), kTargetA);
}

// --- Queue, cancel ------------------------------------------------------------------------

TEST(JobEngine, AFullQueueRefusesTheNextJobNamingTheDepth) {
  Rig rig(kAllCaps, /*max_queue_depth=*/2);
  const std::uint64_t running = rig.submit(joint_move(kTargetA));
  const std::uint64_t q1 = rig.submit(joint_move(kTargetB));
  rig.submit(joint_move(kTargetA));
  EXPECT_EQ(rig.state(running), v1::JOB_STATE_RUNNING);
  EXPECT_EQ(rig.engine.queued(), 2u);
  const std::size_t events = rig.events.size();

  const v1::SubmitJobReply full = rig.submit_reply(joint_move(kTargetB));
  EXPECT_EQ(full.state(), v1::JOB_STATE_REJECTED);
  EXPECT_EQ(full.job_id(), 0u);
  EXPECT_EQ(full.error().code(), v1::QUEUE_FULL);
  EXPECT_NE(full.error().message().find("2 queued"), std::string::npos) << full.error().message();
  EXPECT_EQ(rig.events.size(), events);  // nothing announced
  EXPECT_EQ(rig.engine.queued(), 2u);

  // A place in the queue frees one.
  ASSERT_TRUE(rig.engine.cancel(q1, "alice"));
  EXPECT_EQ(rig.submit_reply(joint_move(kTargetB)).state(), v1::JOB_STATE_QUEUED);
}

TEST(JobEngine, CancellingAQueuedJobLeavesTheRunningOneAlone) {
  Rig rig;
  const std::uint64_t a = rig.submit(joint_move(kTargetA));
  const std::uint64_t b = rig.submit(joint_move(kTargetB));
  rig.steps(3);
  const std::size_t backend_queue = rig.backend.queued();

  auto cancelled = rig.engine.cancel(b, "bob");
  ASSERT_TRUE(cancelled) << cancelled.error().message();
  EXPECT_EQ(cancelled->state(), v1::JOB_STATE_CANCELLED);
  EXPECT_EQ(cancelled->error().code(), v1::CANCELLED_BY_CLIENT);
  EXPECT_NE(cancelled->error().message().find("bob"), std::string::npos);
  EXPECT_EQ(rig.state(b), v1::JOB_STATE_CANCELLED);
  EXPECT_EQ(rig.events.back().job.job_id(), b);
  EXPECT_EQ(rig.events.back().job.state(), v1::JOB_STATE_CANCELLED);
  EXPECT_EQ(rig.states_of(b), (States{v1::JOB_STATE_QUEUED, v1::JOB_STATE_CANCELLED}));
  EXPECT_EQ(rig.engine.queued(), 0u);
  // The running job's motion goes on untouched.
  EXPECT_EQ(rig.backend.holds(), 0);
  EXPECT_EQ(rig.backend.queued(), backend_queue);
  EXPECT_EQ(rig.state(a), v1::JOB_STATE_RUNNING);
  rig.run_until_idle();
  EXPECT_EQ(rig.state(a), v1::JOB_STATE_SUCCEEDED);
  EXPECT_EQ(rig.backend.pushed().size(), joint_move_plan(kTargetA, home()).frames.size());
}

TEST(JobEngine, CancellingTheRunningJobHoldsTheArmAndStartsTheNext) {
  Rig rig;
  const std::uint64_t a = rig.submit(joint_move(kTargetA));
  const std::uint64_t b = rig.submit(joint_move(kTargetB));
  const std::size_t a_frames = rig.backend.pushed().size();
  rig.steps(10);
  ASSERT_EQ(rig.state(a), v1::JOB_STATE_RUNNING);
  const model::ServoDegrees held = rig.backend.last_commanded();
  const std::uint64_t a_last_played = rig.backend.played().back().seq;

  auto cancelled = rig.engine.cancel(a, "bob");
  ASSERT_TRUE(cancelled) << cancelled.error().message();
  EXPECT_EQ(cancelled->state(), v1::JOB_STATE_CANCELLED);
  EXPECT_EQ(cancelled->error().code(), v1::CANCELLED_BY_CLIENT);
  EXPECT_LT(cancelled->progress(), 1.0);
  EXPECT_EQ(rig.backend.holds(), 1);  // the rest of a's motion was dropped
  EXPECT_EQ(rig.states_of(a),
            (States{v1::JOB_STATE_QUEUED, v1::JOB_STATE_RUNNING, v1::JOB_STATE_CANCELLED}));

  // b is planned again from where the arm was held (off this thread), then starts.
  EXPECT_TRUE(rig.engine.planning());
  EXPECT_EQ(rig.state(b), v1::JOB_STATE_QUEUED);
  rig.settle();
  EXPECT_EQ(rig.state(b), v1::JOB_STATE_RUNNING);
  const Plan from_held = joint_move_plan(kTargetB, held);
  ASSERT_EQ(rig.backend.queued(), from_held.frames.size());
  const std::vector<model::ServoDegrees> b_frames = rig.pushed_from(a_frames);
  ASSERT_EQ(b_frames.size(), from_held.frames.size());
  for (std::size_t i = 0; i < b_frames.size(); ++i) expect_near(b_frames[i], from_held.frames[i]);
  // Nothing of a's plays after the cancel.
  rig.step();
  EXPECT_GT(rig.backend.played().back().seq, a_frames);
  EXPECT_EQ(a_last_played, 10u);
  rig.run_until_idle();
  EXPECT_EQ(rig.state(b), v1::JOB_STATE_SUCCEEDED);
  EXPECT_EQ(rig.state(a), v1::JOB_STATE_CANCELLED);
  expect_near(rig.backend.last_commanded(), kTargetB);
}

TEST(JobEngine, CancellingAnUnknownOrFinishedJobIsAnError) {
  Rig rig;
  auto unknown = rig.engine.cancel(999, "bob");
  ASSERT_FALSE(unknown);
  EXPECT_EQ(unknown.error().code(), v1::JOB_NOT_FOUND);
  EXPECT_EQ(unknown.error().field(), "job_id");
  EXPECT_NE(unknown.error().message().find("999"), std::string::npos);

  const std::uint64_t a = rig.submit(joint_move(kTargetA));
  rig.run_until_idle();
  ASSERT_EQ(rig.state(a), v1::JOB_STATE_SUCCEEDED);
  const std::size_t events = rig.events.size();
  auto finished = rig.engine.cancel(a, "bob");
  ASSERT_FALSE(finished);
  EXPECT_EQ(finished.error().code(), v1::JOB_FINISHED);
  EXPECT_NE(finished.error().message().find("SUCCEEDED"), std::string::npos)
      << finished.error().message();
  EXPECT_EQ(rig.state(a), v1::JOB_STATE_SUCCEEDED);
  EXPECT_EQ(rig.events.size(), events);
  EXPECT_EQ(rig.backend.holds(), 0);
}

// --- E-stop, faults, shutdown -------------------------------------------------------------

TEST(JobEngine, TheEStopEndsEveryJobAndRefusesNewOnesUntilReset) {
  Rig rig;
  const std::uint64_t a = rig.submit(joint_move(kTargetA));
  const std::uint64_t b = rig.submit(joint_move(kTargetB));
  const std::uint64_t c = rig.submit(joint_move(kTargetA));
  rig.steps(5);

  rig.engine.estop("red button", "bob");
  EXPECT_TRUE(rig.engine.estopped());
  const v1::Job ja = rig.job(a);
  EXPECT_EQ(ja.state(), v1::JOB_STATE_FAILED);
  EXPECT_EQ(ja.error().code(), v1::ESTOPPED);
  EXPECT_NE(ja.error().message().find("red button"), std::string::npos);
  EXPECT_NE(ja.error().message().find("bob"), std::string::npos);
  for (std::uint64_t id : {b, c}) {
    const v1::Job j = rig.job(id);
    EXPECT_EQ(j.state(), v1::JOB_STATE_CANCELLED) << id;
    EXPECT_EQ(j.error().code(), v1::ESTOPPED) << id;
  }
  EXPECT_EQ(rig.backend.queued(), 0u);
  EXPECT_GE(rig.backend.holds(), 1);
  EXPECT_EQ(rig.engine.running(), nullptr);
  EXPECT_EQ(rig.engine.queued(), 0u);

  // Nothing moves, and nothing is accepted.
  const std::size_t played = rig.backend.played().size();
  const std::size_t pushed = rig.backend.pushed().size();
  const v1::SubmitJobReply refused = rig.submit_reply(joint_move(kTargetB));
  EXPECT_EQ(refused.state(), v1::JOB_STATE_REJECTED);
  EXPECT_EQ(refused.error().code(), v1::ESTOP_ACTIVE);
  EXPECT_EQ(refused.job_id(), 0u);
  rig.steps(5);
  EXPECT_EQ(rig.backend.played().size(), played);
  EXPECT_EQ(rig.backend.pushed().size(), pushed);

  rig.engine.reset_estop("bob");
  EXPECT_FALSE(rig.engine.estopped());
  const std::uint64_t d = rig.submit(joint_move(kTargetB));
  EXPECT_GT(d, c);
  rig.run_until_idle();
  EXPECT_EQ(rig.state(d), v1::JOB_STATE_SUCCEEDED);
  expect_near(rig.backend.last_commanded(), kTargetB);
}

TEST(JobEngine, ABackendFaultFailsTheRunningJobWithTheFault) {
  Rig rig;
  const std::uint64_t a = rig.submit(joint_move(kTargetA));
  rig.steps(5);
  rig.backend.report_fault("physics diverged at t = 0.1 s");
  rig.step();
  const v1::Job j = rig.job(a);
  EXPECT_EQ(j.state(), v1::JOB_STATE_FAILED);
  EXPECT_EQ(j.error().code(), v1::BACKEND_FAULT);
  EXPECT_NE(j.error().message().find("physics diverged at t = 0.1 s"), std::string::npos)
      << j.error().message();
  EXPECT_EQ(rig.backend.holds(), 1);
  EXPECT_EQ(rig.backend.queued(), 0u);
  EXPECT_EQ(rig.engine.running(), nullptr);
  EXPECT_EQ(rig.events.back().job.state(), v1::JOB_STATE_FAILED);
}

// An e-stop holds the arm even with no job running (the arm may still be settling, or moving
// on a backend's own queue).
TEST(JobEngine, AnEStopWithNoJobRunningStillHoldsTheArm) {
  Rig rig;
  ASSERT_EQ(rig.engine.running(), nullptr);
  rig.engine.estop("nothing running", "bob");
  EXPECT_EQ(rig.backend.holds(), 1);
  EXPECT_TRUE(rig.engine.estopped());
}

TEST(JobEngine, ABackendFaultEndsTheQueueTooAndNothingStartsUntilItClears) {
  Rig rig;
  const std::uint64_t a = rig.submit(joint_move(kTargetA));
  const std::uint64_t b = rig.submit(joint_move(kTargetB));
  rig.steps(3);
  const std::size_t pushed = rig.backend.pushed().size();
  rig.backend.report_fault("serial link silent for 200 ms");
  rig.step();
  EXPECT_EQ(rig.state(a), v1::JOB_STATE_FAILED);
  const v1::Job jb = rig.job(b);
  EXPECT_EQ(jb.state(), v1::JOB_STATE_CANCELLED);
  EXPECT_EQ(jb.error().code(), v1::BACKEND_FAULT);
  EXPECT_NE(jb.error().message().find("not started"), std::string::npos) << jb.error().message();
  EXPECT_EQ(rig.backend.pushed().size(), pushed) << "nothing was pushed to the faulted backend";
  EXPECT_EQ(rig.engine.queued(), 0u);
  const v1::SubmitJobReply refused = rig.submit_reply(joint_move(kTargetB));
  EXPECT_EQ(refused.state(), v1::JOB_STATE_REJECTED);
  EXPECT_EQ(refused.error().code(), v1::BACKEND_FAULT);
  EXPECT_NE(refused.error().message().find("serial link silent"), std::string::npos);
  rig.backend.clear_fault();
  rig.step();
  rig.submit(joint_move(kTargetB));
}

TEST(JobEngine, ARefusedSetpointFailsTheRunningJobNamingTheRefusal) {
  Rig rig;
  const std::uint64_t a = rig.submit(joint_move(kTargetA));
  rig.steps(5);
  rig.backend.refuse_next("M2 = 170 is outside 15..165");
  const BackendState s = rig.step();
  ASSERT_FALSE(s.refusal.empty());
  const v1::Job j = rig.job(a);
  EXPECT_EQ(j.state(), v1::JOB_STATE_FAILED);
  EXPECT_EQ(j.error().code(), v1::BACKEND_FAULT);
  EXPECT_NE(j.error().message().find("refused"), std::string::npos) << j.error().message();
  EXPECT_NE(j.error().message().find("M2 = 170 is outside 15..165"), std::string::npos)
      << j.error().message();
  EXPECT_EQ(rig.backend.holds(), 1);
  EXPECT_EQ(rig.backend.queued(), 0u);
  EXPECT_EQ(rig.backend.played().size(), 5u);
}

TEST(JobEngine, ShutdownEndsEveryJobAndRefusesNewOnes) {
  Rig rig;
  const std::uint64_t a = rig.submit(joint_move(kTargetA));
  const std::uint64_t b = rig.submit(joint_move(kTargetB));
  rig.steps(3);
  rig.engine.shutdown("the gateway is stopping");
  const v1::Job ja = rig.job(a);
  EXPECT_EQ(ja.state(), v1::JOB_STATE_FAILED);
  EXPECT_EQ(ja.error().code(), v1::SHUTTING_DOWN);
  EXPECT_EQ(ja.error().message(), "the gateway is stopping");
  const v1::Job jb = rig.job(b);
  EXPECT_EQ(jb.state(), v1::JOB_STATE_CANCELLED);
  EXPECT_EQ(jb.error().code(), v1::SHUTTING_DOWN);
  EXPECT_EQ(rig.backend.queued(), 0u);
  EXPECT_GE(rig.backend.holds(), 1);

  const v1::SubmitJobReply refused = rig.submit_reply(joint_move(kTargetB));
  EXPECT_EQ(refused.state(), v1::JOB_STATE_REJECTED);
  EXPECT_EQ(refused.error().code(), v1::SHUTTING_DOWN);
  EXPECT_EQ(refused.job_id(), 0u);
  // Not even a reset of the e-stop reopens it.
  rig.engine.reset_estop("bob");
  EXPECT_EQ(rig.submit_reply(joint_move(kTargetB)).error().code(), v1::SHUTTING_DOWN);
}

// --- Planning off the engine's thread ------------------------------------------------------

// The largest trajectory the default limits allow (some 100 ms of planning on this machine).
v1::JobSpec largest_trajectory() {
  v1::JobSpec spec;
  v1::Trajectory* t = spec.mutable_trajectory();
  const int n = static_cast<int>(planner().options().max_waypoints);
  for (int i = 0; i < n; ++i) {
    const double a = 5.0 * 2.0 * M_PI * i / n;
    v1::PointMm* p = t->add_waypoints();
    p->set_x_mm(200.0 + 60.0 * std::cos(a));
    p->set_y_mm(60.0 * std::sin(a));
    p->set_z_mm(150.0);
  }
  t->set_sample_step_mm(0.1);
  t->set_speed_fraction(1.0);
  return spec;
}

// Submits without waiting: the reply is stored when it comes.
struct PendingReply {
  std::optional<v1::SubmitJobReply> reply;
  JobEngine::SubmitDone done() {
    return [this](const v1::SubmitJobReply& r) { reply = r; };
  }
};

TEST(JobEngine, SubmitReturnsBeforeThePlanIsMadeAndAnswersWhenItIs) {
  Rig rig;
  PendingReply p;
  rig.engine.submit(largest_trajectory(), "alice", 7, p.done());
  EXPECT_FALSE(p.reply) << "answered before its plan was made";
  EXPECT_TRUE(rig.engine.planning());
  EXPECT_TRUE(rig.events.empty());
  rig.settle();
  ASSERT_TRUE(p.reply);
  EXPECT_EQ(p.reply->state(), v1::JOB_STATE_QUEUED) << p.reply->error().message();
  EXPECT_EQ(rig.state(p.reply->job_id()), v1::JOB_STATE_RUNNING);
}

TEST(JobEngine, AnEStopDuringPlanningActsAtOnceAndRejectsTheSubmissionsBeingPlanned) {
  Rig rig;
  const std::uint64_t a = rig.submit(joint_move(kTargetA));
  rig.steps(3);
  PendingReply big, next;
  rig.engine.submit(largest_trajectory(), "alice", 8, big.done());
  rig.engine.submit(joint_move(kTargetB), "carol", 9, next.done());
  ASSERT_TRUE(rig.engine.planning());
  const int holds = rig.backend.holds();

  rig.engine.estop("hand in the cell", "bob");  // returns without waiting for the plan
  EXPECT_GT(rig.backend.holds(), holds);
  EXPECT_EQ(rig.state(a), v1::JOB_STATE_FAILED);
  EXPECT_FALSE(rig.engine.planning());
  for (const PendingReply* p : {&big, &next}) {
    ASSERT_TRUE(p->reply) << "a submission being planned was not answered by the e-stop";
    EXPECT_EQ(p->reply->state(), v1::JOB_STATE_REJECTED);
    EXPECT_EQ(p->reply->error().code(), v1::ESTOP_ACTIVE);
    EXPECT_NE(p->reply->error().message().find("hand in the cell"), std::string::npos)
        << p->reply->error().message();
    EXPECT_EQ(p->reply->job_id(), 0u);
  }
  // The abandoned plan's result, when it comes, changes nothing.
  rig.inbox.run_one(std::chrono::seconds(10));
  EXPECT_EQ(rig.backend.queued(), 0u);
  EXPECT_EQ(rig.engine.running(), nullptr);
  EXPECT_EQ(rig.engine.queued(), 0u);
}

TEST(JobEngine, ShutdownDuringPlanningRejectsTheSubmissionBeingPlanned) {
  Rig rig;
  PendingReply big;
  rig.engine.submit(largest_trajectory(), "alice", 8, big.done());
  rig.engine.shutdown("SIGTERM");
  ASSERT_TRUE(big.reply);
  EXPECT_EQ(big.reply->error().code(), v1::SHUTTING_DOWN);
  EXPECT_NE(big.reply->error().message().find("SIGTERM"), std::string::npos);
  EXPECT_FALSE(rig.engine.planning());
}

TEST(JobEngine, CancellingAJobWhileItIsPlannedToStartNeverStartsIt) {
  Rig rig;
  const std::uint64_t a = rig.submit(joint_move(kTargetA));
  const std::uint64_t b = rig.submit(largest_trajectory());
  rig.steps(3);
  ASSERT_TRUE(rig.engine.cancel(a, "bob"));  // b is now planned again from where a stopped
  ASSERT_TRUE(rig.engine.planning());
  const std::size_t pushed = rig.backend.pushed().size();
  auto cancelled = rig.engine.cancel(b, "bob");
  ASSERT_TRUE(cancelled) << cancelled.error().message();
  EXPECT_EQ(cancelled->state(), v1::JOB_STATE_CANCELLED);
  EXPECT_FALSE(rig.engine.planning());
  rig.inbox.run_one(std::chrono::seconds(10));  // the abandoned plan
  EXPECT_EQ(rig.backend.pushed().size(), pushed);
  EXPECT_EQ(rig.states_of(b), (States{v1::JOB_STATE_QUEUED, v1::JOB_STATE_CANCELLED}));
}

TEST(JobEngine, APlanPastMaxPlanningIsRejectedAsLimitExceededNamingTheKey) {
  // 1 ms: past the largest trajectory's planning, within a joint move's (a wall-clock limit, so
  // a sanitizer build's is scaled).
  Rig rig(kAllCaps, 16, 100, /*max_planning_s=*/braccio::testing::scaled_seconds(0.001));
  const v1::SubmitJobReply r = rig.submit_reply(largest_trajectory());
  EXPECT_EQ(r.state(), v1::JOB_STATE_REJECTED);
  EXPECT_EQ(r.error().code(), v1::LIMIT_EXCEEDED);
  EXPECT_NE(r.error().message().find("limits.max_planning_s"), std::string::npos)
      << r.error().message();
  // A small job still fits in the time.
  EXPECT_EQ(rig.submit_reply(joint_move(kTargetA)).state(), v1::JOB_STATE_QUEUED);
}

TEST(JobEngine, SubmissionsPlannedAtOnceKeepTheirOrderAndEachStartsWhereTheLastEnds) {
  Rig rig;
  PendingReply pa, pb, pc;
  rig.engine.submit(joint_move(kTargetA), "alice", 7, pa.done());
  rig.engine.submit(joint_move(kTargetB), "alice", 7, pb.done());
  rig.engine.submit(joint_move(kTargetA), "alice", 7, pc.done());
  // Each waits for the plan before it: the queue-full count includes them.
  EXPECT_EQ(rig.engine.queued(), 0u);
  rig.settle();
  ASSERT_TRUE(pa.reply && pb.reply && pc.reply);
  EXPECT_LT(pa.reply->job_id(), pb.reply->job_id());
  EXPECT_LT(pb.reply->job_id(), pc.reply->job_id());
  rig.run_until_idle();
  for (const PendingReply* p : {&pa, &pb, &pc})
    EXPECT_EQ(rig.state(p->reply->job_id()), v1::JOB_STATE_SUCCEEDED);
  expect_near(rig.backend.last_commanded(), kTargetA);
}

TEST(JobEngine, SubmissionsBeingPlannedCountTowardsTheQueueDepth) {
  Rig rig(kAllCaps, 2);
  PendingReply p1, p2, p3;
  rig.engine.submit(joint_move(kTargetA), "alice", 7, p1.done());
  rig.engine.submit(joint_move(kTargetB), "alice", 7, p2.done());
  rig.engine.submit(joint_move(kTargetA), "alice", 7, p3.done());
  ASSERT_TRUE(p3.reply) << "the third should be refused at once";
  EXPECT_EQ(p3.reply->error().code(), v1::QUEUE_FULL);
  rig.settle();
  EXPECT_EQ(p1.reply->state(), v1::JOB_STATE_QUEUED);
  EXPECT_EQ(p2.reply->state(), v1::JOB_STATE_QUEUED);
}

// --- Pick and place supervision -------------------------------------------------------------

TEST(JobEngine, APickThatHoldsNothingFailsGraspFailedAtTheEndOfTheLift) {
  Rig rig(kAllCaps);
  rig.backend.set_objects({ball(ObjectGrasp::kFree)});
  const Plan plan = pick_place_plan(home());
  ASSERT_TRUE(plan.grasp);
  const std::uint64_t id = rig.submit(ball_pick_place_spec());
  ASSERT_EQ(rig.backend.pushed().size(), plan.frames.size());

  // Nothing is checked before the lift has ended.
  rig.steps(plan.grasp->held_from);
  ASSERT_EQ(rig.state(id), v1::JOB_STATE_RUNNING);
  EXPECT_EQ(rig.job(id).phase(), "lift");
  rig.step();
  const v1::Job j = rig.job(id);
  EXPECT_EQ(j.state(), v1::JOB_STATE_FAILED);
  EXPECT_EQ(j.error().code(), v1::GRASP_FAILED);
  EXPECT_NE(j.error().message().find("nothing grasped"), std::string::npos) << j.error().message();
  EXPECT_NE(j.error().message().find("ball free"), std::string::npos) << j.error().message();
  EXPECT_EQ(rig.backend.holds(), 1);
  EXPECT_EQ(rig.backend.queued(), 0u);
}

// Plays a pick/place frame by frame, the fake's ball `grasp_at(k)` while setpoint k plays.
template <class GraspAt>
void play_pick_place(Rig& rig, std::uint64_t id, std::size_t frames, GraspAt grasp_at) {
  for (std::size_t k = 0; k < frames + 3; ++k) {
    rig.backend.set_grasp("ball", grasp_at(static_cast<int>(k)));
    rig.step();
    if (rig.state(id) != v1::JOB_STATE_RUNNING) return;
  }
}

// The firmware in the loop's flake: a frame naming an older setpoint than the frame before
// (the emulator's pulses matched to setpoints alike at a phase's end) announced 'approach'
// again after 'descend'. What was played stays played: each phase is announced once, in order.
TEST(JobEngine, AnOlderExecutedSeqThanReportedBeforeAnnouncesNoPhaseAgain) {
  Rig rig(kAllCaps);
  rig.backend.set_objects({ball(ObjectGrasp::kHeld)});
  const std::uint64_t id = rig.submit(ball_pick_place_spec());
  BackendState s;
  for (int k = 0; k < 1000 && rig.job(id).phase() != "descend"; ++k) s = rig.step();
  ASSERT_EQ(rig.job(id).phase(), "descend");
  BackendState older = s;
  older.executed_seq -= 3;  // back into the approach, which ended a frame ago
  rig.engine.on_state(older);
  EXPECT_EQ(rig.job(id).phase(), "descend");
  rig.engine.on_state(s);
  std::vector<std::string> phases;
  for (const v1::Job& j : rig.events_of(id)) {
    if (j.state() == v1::JOB_STATE_RUNNING && (phases.empty() || phases.back() != j.phase()))
      phases.push_back(j.phase());
  }
  EXPECT_EQ(phases, (std::vector<std::string>{"approach", "descend"}));
}

TEST(JobEngine, ADropDuringTheTransferFailsObjectDroppedNamingTheObjectAndPhase) {
  Rig rig(kAllCaps);
  rig.backend.set_objects({ball(ObjectGrasp::kFree)});
  const Plan plan = pick_place_plan(home());
  ASSERT_TRUE(plan.grasp);
  ASSERT_EQ(plan.phases[4].name, "transfer");
  ASSERT_EQ(plan.phases[4].first_frame, plan.grasp->held_from);
  const int close = plan.phases[2].first_frame;
  const int drop = plan.grasp->held_from + 5;
  ASSERT_LT(drop, plan.phases[5].first_frame);
  const std::uint64_t id = rig.submit(ball_pick_place_spec());
  play_pick_place(rig, id, plan.frames.size(), [&](int k) {
    if (k < close) return ObjectGrasp::kFree;
    return k < drop ? ObjectGrasp::kHeld : ObjectGrasp::kDropped;
  });
  const v1::Job j = rig.job(id);
  EXPECT_EQ(j.state(), v1::JOB_STATE_FAILED);
  EXPECT_EQ(j.error().code(), v1::OBJECT_DROPPED);
  EXPECT_NE(j.error().message().find("ball"), std::string::npos) << j.error().message();
  EXPECT_NE(j.error().message().find("'transfer'"), std::string::npos) << j.error().message();
  EXPECT_NE(j.error().message().find("dropped"), std::string::npos) << j.error().message();
  // It failed on the frame the drop was reported.
  EXPECT_EQ(rig.backend.played().size(), static_cast<std::size_t>(drop + 1));
  EXPECT_EQ(rig.backend.holds(), 1);
  EXPECT_EQ(rig.backend.queued(), 0u);
}

// A ball held at the close and lost during the lift was once reported "nothing grasped".
TEST(JobEngine, ADropDuringTheLiftIsObjectDroppedNotNothingGrasped) {
  Rig rig(kAllCaps);
  rig.backend.set_objects({ball(ObjectGrasp::kFree)});
  const Plan plan = pick_place_plan(home());
  ASSERT_EQ(plan.phases[3].name, "lift");
  const int close = plan.phases[2].first_frame;
  const int lift = plan.phases[3].first_frame;
  const int drop = lift + (plan.grasp->held_from - lift) / 2;
  ASSERT_GT(drop, lift);
  ASSERT_LT(drop, plan.grasp->held_from);
  const std::uint64_t id = rig.submit(ball_pick_place_spec());
  play_pick_place(rig, id, plan.frames.size(), [&](int k) {
    if (k < close) return ObjectGrasp::kFree;
    return k < drop ? ObjectGrasp::kHeld : ObjectGrasp::kDropped;
  });
  const v1::Job j = rig.job(id);
  EXPECT_EQ(j.state(), v1::JOB_STATE_FAILED);
  EXPECT_EQ(j.error().code(), v1::OBJECT_DROPPED) << j.error().message();
  EXPECT_NE(j.error().message().find("'lift'"), std::string::npos) << j.error().message();
  EXPECT_EQ(j.phase(), "lift");
  EXPECT_EQ(rig.backend.played().size(), static_cast<std::size_t>(drop + 1));
}

TEST(JobEngine, APickPlaceThatHoldsTheObjectThroughoutSucceeds) {
  Rig rig(kAllCaps);
  rig.backend.set_objects({ball(ObjectGrasp::kFree)});
  const Plan plan = pick_place_plan(home());
  const int close = plan.phases[2].first_frame;
  const int open = plan.grasp->held_until;
  const std::uint64_t id = rig.submit(ball_pick_place_spec());
  play_pick_place(rig, id, plan.frames.size(), [&](int k) {
    return k >= close && k < open + 2 ? ObjectGrasp::kHeld : ObjectGrasp::kFree;
  });
  EXPECT_EQ(rig.state(id), v1::JOB_STATE_SUCCEEDED) << rig.job(id).error().message();
  EXPECT_EQ(rig.backend.played().size(), plan.frames.size());
}

TEST(JobEngine, APickPlaceOnABackendWithoutGraspStateIsNotChecked) {
  Rig rig(kNoCaps);  // the Mega: no measured joints, no object poses, no grasp state
  rig.backend.set_kind(BackendKind::kMega);
  rig.backend.set_objects({ball(ObjectGrasp::kFree)});
  const Plan plan = pick_place_plan(home());
  const std::uint64_t id = rig.submit(ball_pick_place_spec());
  ASSERT_EQ(rig.backend.pushed().size(), plan.frames.size());
  // What the test sets is never reported (grasp unknown), and nothing is failed for it.
  play_pick_place(rig, id, plan.frames.size(), [](int) { return ObjectGrasp::kDropped; });
  ASSERT_EQ(rig.backend.latest().objects.size(), 1u);
  EXPECT_EQ(rig.backend.latest().objects[0].grasp, ObjectGrasp::kUnknown);
  const v1::Job j = rig.job(id);
  EXPECT_EQ(j.state(), v1::JOB_STATE_SUCCEEDED) << j.error().message();
  EXPECT_EQ(rig.backend.played().size(), plan.frames.size());
  EXPECT_EQ(rig.backend.holds(), 0);

  // Every phase was announced, in order, as the arm reached it.
  std::vector<std::string> phases;
  std::vector<std::uint32_t> indices;
  for (const v1::Job& e : rig.events_of(id)) {
    if (e.state() != v1::JOB_STATE_RUNNING) continue;
    phases.push_back(e.phase());
    indices.push_back(e.phase_index());
  }
  EXPECT_EQ(phases, (std::vector<std::string>{"approach", "descend", "close", "lift", "transfer",
                                              "descend", "open", "retreat"}));
  EXPECT_EQ(indices, (std::vector<std::uint32_t>{0, 1, 2, 3, 4, 5, 6, 7}));
  EXPECT_EQ(j.phase_count(), 8u);
}

// --- Placement ------------------------------------------------------------------------------

// A pick/place played on the fake with the ball held from the close to the release, the scene's
// objects (their ends) as given: the job at its end.
v1::Job placed_job(BackendCapabilities caps, std::vector<ObjectReport> objects) {
  Rig rig(caps);
  rig.backend.set_objects(std::move(objects));
  const Plan plan = pick_place_plan(home());
  const int close = plan.phases[2].first_frame;
  const int open = plan.grasp->held_until;
  const std::uint64_t id = rig.submit(ball_pick_place_spec());  // placed at (-130, 130, 20) mm
  play_pick_place(rig, id, plan.frames.size(), [&](int k) {
    return k >= close && k < open + 2 ? ObjectGrasp::kHeld : ObjectGrasp::kFree;
  });
  return rig.job(id);
}

ObjectReport object_at(const std::string& name, double x_mm, double y_mm, bool predicted = false) {
  ObjectReport o;
  o.name = name;
  o.X_WO.translation() = Eigen::Vector3d(x_mm, y_mm, 20.0) * 1e-3;
  o.grasp = predicted ? ObjectGrasp::kUnknown : ObjectGrasp::kFree;
  o.predicted = predicted;
  return o;
}

TEST(JobEngine, APlacementPastTheToleranceSucceedsWithAWarningSayingWhereTheObjectEnded) {
  // The ball held since the lift is the one judged, not the box that is nearer the place point.
  const v1::Job j =
      placed_job(kAllCaps, {object_at("ball", -121.0, 130.0), object_at("box", -131, 127)});
  ASSERT_EQ(j.state(), v1::JOB_STATE_SUCCEEDED) << j.error().message();
  ASSERT_TRUE(j.has_place_error_mm());
  EXPECT_NEAR(j.place_error_mm(), 9.0, 1e-9);
  ASSERT_EQ(j.warnings_size(), 1);
  EXPECT_EQ(j.warnings(0),
            "the ball ended 9.0 mm from the place point (-130.0, 130.0) mm, at (-121.0, 130.0, "
            "20.0) mm: past limits.place_tolerance_mm (5.0)");
  ASSERT_EQ(j.final_objects_size(), 2);
  EXPECT_EQ(j.final_objects(0).name(), "ball");
  EXPECT_NEAR(j.final_objects(0).pose().x_mm(), -121.0, 1e-9);
  EXPECT_EQ(j.final_objects(0).grasp(), v1::GRASP_STATE_FREE);
}

TEST(JobEngine, APlacementWithinTheToleranceHasItsErrorAndNoWarning) {
  const v1::Job j = placed_job(kAllCaps, {object_at("ball", -128.0, 131.5)});
  ASSERT_EQ(j.state(), v1::JOB_STATE_SUCCEEDED) << j.error().message();
  EXPECT_NEAR(j.place_error_mm(), std::hypot(2.0, 1.5), 1e-9);
  EXPECT_EQ(j.warnings_size(), 0);
}

TEST(JobEngine, APredictedPlacementIsJudgedOnTheNearestObjectAndSaysItIsPredicted) {
  // A Mega's shadow twin: no grasp seen, so the object nearest the place point is the placed one.
  const v1::Job j =
      placed_job(BackendCapabilities{.predicted_object_poses = true},
                 {object_at("box", 100.0, 0.0, true), object_at("ball", -130.0, 137.0, true)});
  ASSERT_EQ(j.state(), v1::JOB_STATE_SUCCEEDED) << j.error().message();
  EXPECT_NEAR(j.place_error_mm(), 7.0, 1e-9);
  ASSERT_EQ(j.warnings_size(), 1);
  EXPECT_NE(j.warnings(0).find("the ball ended 7.0 mm"), std::string::npos) << j.warnings(0);
  EXPECT_NE(j.warnings(0).find("as the shadow twin predicts it"), std::string::npos)
      << j.warnings(0);
  EXPECT_TRUE(j.final_objects(1).predicted());
}

TEST(JobEngine, WithoutObjectPosesAPickPlaceHasNoPlacementAndOtherJobsNever) {
  EXPECT_FALSE(placed_job(kNoCaps, {object_at("ball", -121.0, 130.0)}).has_place_error_mm());
  Rig rig(kAllCaps);
  rig.backend.set_objects({object_at("ball", -121.0, 130.0)});
  const std::uint64_t id = rig.submit(joint_move(kTargetA));
  for (int k = 0; k < 2000 && rig.state(id) != v1::JOB_STATE_SUCCEEDED; ++k) rig.step();
  ASSERT_EQ(rig.state(id), v1::JOB_STATE_SUCCEEDED);
  EXPECT_FALSE(rig.job(id).has_place_error_mm());
  EXPECT_EQ(rig.job(id).final_objects_size(), 1) << "every job says where the objects ended";
}

// --- Arrival --------------------------------------------------------------------------------

TEST(JobEngine, WithMeasuredJointsAJobEndsOnceTheArmHasArrived) {
  Rig rig(kAllCaps);
  rig.backend.set_measured_offset({3.0, 0, 0, 0, 0, 0});  // M1 lags 3 deg behind
  const std::size_t n = joint_move_plan(kTargetA, home()).frames.size();
  const std::uint64_t id = rig.submit(joint_move(kTargetA));
  rig.steps(static_cast<int>(n));
  ASSERT_EQ(rig.backend.queued(), 0u);
  const v1::Job at_last = rig.job(id);
  EXPECT_EQ(at_last.state(), v1::JOB_STATE_RUNNING);
  EXPECT_DOUBLE_EQ(at_last.progress(), 1.0);
  rig.steps(5);
  EXPECT_EQ(rig.state(id), v1::JOB_STATE_RUNNING);
  rig.backend.set_measured_offset({0.5, 0, 0, 0, 0, -4.0});  // M6 (the gripper) is not checked
  rig.step();
  EXPECT_EQ(rig.state(id), v1::JOB_STATE_SUCCEEDED);
}

TEST(JobEngine, WithMeasuredJointsAJobThatNeverArrivesEndsAfterHalfASecond) {
  Rig rig(kAllCaps);
  rig.backend.set_measured_offset({0, 0, -2.0, 0, 0, 0});
  const std::size_t n = joint_move_plan(kTargetA, home()).frames.size();
  const std::uint64_t id = rig.submit(joint_move(kTargetA));
  rig.steps(static_cast<int>(n));
  int settle = 0;
  while (rig.state(id) == v1::JOB_STATE_RUNNING && settle < 100) {
    rig.step();
    ++settle;
  }
  EXPECT_EQ(rig.state(id), v1::JOB_STATE_SUCCEEDED);
  // 25 servo frames (0.5 s) counting the one that played the last setpoint.
  EXPECT_GE(settle, 20);
  EXPECT_LE(settle, 25);
}

TEST(JobEngine, WithoutMeasuredJointsAJobEndsWithItsLastSetpoint) {
  Rig rig(kNoCaps);
  rig.backend.set_measured_offset({10.0, 10.0, 10.0, 10.0, 10.0, 10.0});  // never reported
  const std::size_t n = joint_move_plan(kTargetA, home()).frames.size();
  const std::uint64_t id = rig.submit(joint_move(kTargetA));
  rig.steps(static_cast<int>(n) - 1);
  EXPECT_EQ(rig.state(id), v1::JOB_STATE_RUNNING);
  const BackendState last = rig.step();
  EXPECT_FALSE(last.measured);
  EXPECT_EQ(rig.state(id), v1::JOB_STATE_SUCCEEDED);
}

// --- Store, rejection ---------------------------------------------------------------------

JobRecord record(std::uint64_t id, v1::JobState state) {
  JobRecord r;
  r.job.set_job_id(id);
  r.job.set_state(state);
  return r;
}

std::vector<std::uint64_t> ids(const v1::JobList& list) {
  std::vector<std::uint64_t> out;
  for (const v1::Job& j : list.jobs()) out.push_back(j.job_id());
  return out;
}

TEST(InMemoryJobStore, KeepsTheLastFinishedJobsAndEveryUnfinishedOne) {
  InMemoryJobStore store(3);
  EXPECT_EQ(store.next_id(), 1u);
  EXPECT_EQ(store.next_id(), 2u);
  store.put(record(1, v1::JOB_STATE_QUEUED));
  store.put(record(2, v1::JOB_STATE_RUNNING));
  store.put(record(3, v1::JOB_STATE_SUCCEEDED));
  store.put(record(4, v1::JOB_STATE_FAILED));
  store.put(record(5, v1::JOB_STATE_CANCELLED));
  store.put(record(4, v1::JOB_STATE_FAILED));  // written again: still one finished job
  store.put(record(6, v1::JOB_STATE_REJECTED));
  EXPECT_EQ(store.size(), 5u);
  EXPECT_FALSE(store.get(3));  // the oldest finished one went
  for (std::uint64_t id : {1, 2, 4, 5, 6}) EXPECT_TRUE(store.get(id)) << id;
  store.put(record(7, v1::JOB_STATE_SUCCEEDED));
  EXPECT_FALSE(store.get(4));
  EXPECT_EQ(store.get(1)->state(), v1::JOB_STATE_QUEUED);

  v1::ListJobs all;
  all.set_include_finished(true);
  EXPECT_EQ(ids(store.list(all)), (std::vector<std::uint64_t>{7, 6, 5, 2, 1}));
  EXPECT_EQ(ids(store.list(v1::ListJobs())), (std::vector<std::uint64_t>{2, 1}));
  all.set_max_jobs(2);
  EXPECT_EQ(ids(store.list(all)), (std::vector<std::uint64_t>{7, 6}));

  // A job finishing later is kept; the unfinished ones never go.
  store.put(record(1, v1::JOB_STATE_SUCCEEDED));
  EXPECT_FALSE(store.get(5));
  EXPECT_TRUE(store.get(1));
  EXPECT_TRUE(store.get(2));
}

TEST(InMemoryJobStore, KeepsTheFinishedRecordsWithinTheirBytesToo) {
  // Trajectories of 2000 waypoints: about 50 kB of spec each.
  auto big = [](std::uint64_t id) {
    JobRecord r = record(id, v1::JOB_STATE_SUCCEEDED);
    for (int i = 0; i < 2000; ++i) {
      v1::PointMm* p = r.spec.mutable_trajectory()->add_waypoints();
      p->set_x_mm(200.125 + i);
      p->set_y_mm(-100.375);
      p->set_z_mm(150.5);
    }
    return r;
  };
  const std::size_t one = big(1).job.ByteSizeLong() + big(1).spec.ByteSizeLong();
  ASSERT_GT(one, 40000u);
  InMemoryJobStore store(1000, 3 * one);  // room for three, though the count allows 1000
  store.put(record(100, v1::JOB_STATE_RUNNING));
  for (std::uint64_t id = 1; id <= 5; ++id) store.put(big(id));
  EXPECT_LE(store.finished_bytes(), 3 * one);
  EXPECT_FALSE(store.get(1));
  EXPECT_FALSE(store.get(2));
  for (std::uint64_t id : {3, 4, 5, 100}) EXPECT_TRUE(store.get(id)) << id;
}

TEST(JobEngine, FinishedJobsBeyondTheHistoryAreForgotten) {
  Rig rig(kAllCaps, 16, /*history=*/2);
  std::vector<std::uint64_t> done;
  for (int i = 0; i < 4; ++i) done.push_back(rig.submit(joint_move(i % 2 ? kTargetB : kTargetA)));
  rig.run_until_idle();
  EXPECT_FALSE(rig.engine.get(done[0]));
  EXPECT_EQ(rig.engine.get(done[0]).error().code(), v1::JOB_NOT_FOUND);
  EXPECT_FALSE(rig.engine.get(done[1]));
  EXPECT_EQ(rig.state(done[2]), v1::JOB_STATE_SUCCEEDED);
  EXPECT_EQ(rig.state(done[3]), v1::JOB_STATE_SUCCEEDED);
  v1::ListJobs all;
  all.set_include_finished(true);
  EXPECT_EQ(ids(rig.engine.list(all)), (std::vector<std::uint64_t>{done[3], done[2]}));
  EXPECT_EQ(rig.engine.cancel(done[0], "bob").error().code(), v1::JOB_NOT_FOUND);
}

TEST(JobEngine, WithNoHistoryACancelStillAnswersWithTheCancelledJob) {
  Rig rig(kAllCaps, 16, /*history=*/0);
  const std::uint64_t a = rig.submit(joint_move(kTargetA));
  const std::uint64_t b = rig.submit(joint_move(kTargetB));
  for (std::uint64_t id : {b, a}) {
    auto cancelled = rig.engine.cancel(id, "bob");
    ASSERT_TRUE(cancelled) << cancelled.error().message();
    EXPECT_EQ(cancelled->job_id(), id);
    EXPECT_EQ(cancelled->state(), v1::JOB_STATE_CANCELLED);
    EXPECT_EQ(cancelled->error().code(), v1::CANCELLED_BY_CLIENT);
    EXPECT_EQ(rig.events.back().job.state(), v1::JOB_STATE_CANCELLED);
    // Nothing finished is kept.
    EXPECT_EQ(rig.engine.get(id).error().code(), v1::JOB_NOT_FOUND);
  }
  EXPECT_EQ(rig.store.size(), 0u);
}

TEST(JobEngine, AnUnreachablePickIsRejectedWithoutAnIdAndMovesNothing) {
  Rig rig;
  const v1::SubmitJobReply r = rig.submit_reply(ball_pick_place_spec(1000, 0));
  EXPECT_EQ(r.state(), v1::JOB_STATE_REJECTED);
  EXPECT_EQ(r.job_id(), 0u);
  EXPECT_TRUE(r.error().code() == v1::OUTSIDE_WORKSPACE || r.error().code() == v1::UNREACHABLE)
      << v1::ErrorCode_Name(r.error().code());
  EXPECT_EQ(r.error().field(), "pick_place.pick");
  EXPECT_FALSE(r.error().message().empty());
  EXPECT_TRUE(rig.events.empty());
  EXPECT_TRUE(rig.backend.pushed().empty());
  EXPECT_EQ(rig.store.size(), 0u);
  EXPECT_EQ(rig.engine.running(), nullptr);
  rig.steps(3);
  EXPECT_TRUE(rig.backend.played().empty());
  // No id was used up.
  EXPECT_EQ(rig.submit(joint_move(kTargetA)), 1u);
}

TEST(JobEngine, AnInvalidSpecIsRejectedNamingTheField) {
  Rig rig;
  v1::JobSpec spec;
  spec.mutable_joint_move()->add_servo_deg(90.0);
  const v1::SubmitJobReply r = rig.submit_reply(spec);
  EXPECT_EQ(r.state(), v1::JOB_STATE_REJECTED);
  EXPECT_EQ(r.error().code(), v1::INVALID_ARGUMENT);
  EXPECT_EQ(r.error().field(), "joint_move.servo_deg");
  EXPECT_TRUE(rig.events.empty());
  EXPECT_TRUE(rig.backend.pushed().empty());
}

// ListJobs once answered everything asked for, past what a client reads in one frame.
TEST(InMemoryJobStore, OneListAnswersAtMostAThousandJobs) {
  InMemoryJobStore store(5000);
  for (int i = 0; i < 1500; ++i) {
    JobRecord r;
    r.job.set_job_id(store.next_id());
    r.job.set_state(v1::JOB_STATE_SUCCEEDED);
    store.put(r);
  }
  v1::ListJobs all;
  all.set_include_finished(true);
  all.set_max_jobs(100000);
  const v1::JobList list = store.list(all);
  ASSERT_EQ(list.jobs_size(), 1000);
  EXPECT_EQ(list.jobs(0).job_id(), 1500u);
}

}  // namespace
}  // namespace braccio::gateway
