#include "braccio/planning/planner.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "braccio/model/forward_kinematics.hpp"
#include "braccio/model/servo_calibration.hpp"
#include "braccio/planning/spline.hpp"
#include "default_arm.hpp"

namespace braccio::gateway {
namespace {

using test_support::arm;
using test_support::home;
using test_support::kServoFrameS;
using test_support::planner;

void expect_within_limits(const Plan& plan, const model::ServoDegrees& start) {
  const MotionLimits& l = planner().limits();
  const LimitUsage u =
      measure_limits(start, plan.frames, l.max_speed_deg_s, l.max_accel_deg_s2, plan.servo_frame_s);
  EXPECT_LE(u.speed, 1.0 + 1e-9) << "M" << u.worst_joint + 1 << " at frame " << u.worst_frame;
  EXPECT_LE(u.accel, 1.0 + 1e-9) << "M" << u.worst_joint + 1 << " at frame " << u.worst_frame;
}

TEST(Planner, AJointMoveEndsAtItsTargetWithinSpeedAndAcceleration) {
  JointMoveRequest m;
  m.servo_deg = {20.0, 60.0, 120.0, 60.0, 90.0, 40.0};
  m.speed_fraction = 1.0;
  auto plan = planner().joint_move(m, home());
  ASSERT_TRUE(plan) << plan.error().message;
  for (int i = 0; i < 6; ++i) EXPECT_DOUBLE_EQ(plan->frames.back()[i], m.servo_deg[i]);
  expect_within_limits(*plan, home());
  // The base travels 70 deg: no faster than the time-optimal profile at its speed and
  // acceleration limits (a trapezoid if it reaches full speed), and not much slower.
  const double v = planner().limits().max_speed_deg_s[0],
               a = planner().limits().max_accel_deg_s2[0];
  const double optimal = 70.0 > v * v / a ? 70.0 / v + v / a : 2.0 * std::sqrt(70.0 / a);
  EXPECT_GE(plan->duration_s(), optimal - 1e-9);
  EXPECT_LT(plan->duration_s(), optimal + 0.1);
}

TEST(Planner, AJointMoveNamesTheJointOutOfRange) {
  JointMoveRequest m;
  m.servo_deg = {90.0, 170.0, 90.0, 90.0, 90.0, 73.0};
  auto plan = planner().joint_move(m, home());
  ASSERT_FALSE(plan);
  EXPECT_EQ(plan.error().failure, PlanFailure::kInvalidArgument);
  EXPECT_NE(plan.error().message.find("M2"), std::string::npos) << plan.error().message;
  // A count other than 6 cannot reach the planner: the mapping refuses it
  // (JobSpecMapping.AJointMoveNeedsSixAngles).
}

TEST(Planner, PickPlaceHasTheEightPhasesAndStaysWithinLimits) {
  PickPlaceRequest m;
  m.p_pick_m = {-0.130, -0.130, 0.020};
  m.p_place_m = {-0.130, 0.130, 0.020};
  m.object = ObjectKind::kBall;
  auto plan = planner().pick_place(m, home(), std::nullopt);
  ASSERT_TRUE(plan) << plan.error().message;
  std::vector<std::string> names;
  for (const auto& p : plan->phases) names.push_back(p.name);
  EXPECT_EQ(names, (std::vector<std::string>{"approach", "descend", "close", "lift", "transfer",
                                             "descend", "open", "retreat"}));
  expect_within_limits(*plan, home());
  ASSERT_TRUE(plan->grasp);
  EXPECT_LT(plan->grasp->held_from, plan->grasp->held_until);
  // The gripper centre is at the pick point when the close starts.
  auto q = model::servo_to_joints(arm(), plan->frames[plan->phases[2].first_frame]);
  ASSERT_TRUE(q);
  const Eigen::Vector3d p = model::gripper_centre_pose(arm(), *q).translation() * 1e3;
  EXPECT_NEAR((p - Eigen::Vector3d(-130, -130, 20)).norm(), 0.0, 0.5);
}

TEST(Planner, AnUnreachableTrajectorySampleIsNamed) {
  TrajectoryRequest t;
  auto add = [&](double x, double y, double z) {
    t.waypoints_m.push_back(Eigen::Vector3d(x, y, z) * 1e-3);
  };
  add(150, 0, 150);
  add(380, 0, 200);  // 429 mm from the base's foot: outside the workspace
  add(150, 60, 150);
  auto plan = planner().trajectory(t, home());
  ASSERT_FALSE(plan);
  EXPECT_EQ(plan.error().failure, PlanFailure::kOutsideWorkspace) << plan.error().message;
  EXPECT_NE(plan.error().message.find("sample "), std::string::npos) << plan.error().message;
  EXPECT_NE(plan.error().message.find("between waypoints[0] and waypoints[1]"), std::string::npos)
      << plan.error().message;
}

TEST(Planner, ACartesianTrajectoryIsSmoothAndWithinLimits) {
  TrajectoryRequest t;
  for (auto [x, y, z] : {std::array{150.0, -80.0, 120.0},
                         {200.0, -20.0, 90.0},
                         {210.0, 40.0, 110.0},
                         {160.0, 90.0, 140.0}}) {
    t.waypoints_m.push_back(Eigen::Vector3d(x, y, z) * 1e-3);
  }
  t.speed_fraction = 1.0;
  auto plan = planner().trajectory(t, home());
  ASSERT_TRUE(plan) << plan.error().message;
  expect_within_limits(*plan, home());
  // Continuous velocity: no frame-to-frame velocity change above the acceleration limit (checked
  // above) and the path passes through every waypoint.
  for (const Eigen::Vector3d& w : t.waypoints_m) {
    // Distance from the waypoint to the gripper's path (the polyline through the frames' poses).
    const Eigen::Vector3d p = w * 1e3;
    std::vector<Eigen::Vector3d> path;
    for (const auto& f : plan->frames) {
      auto q = model::servo_to_joints(arm(), f);
      ASSERT_TRUE(q);
      path.push_back(model::gripper_centre_pose(arm(), *q).translation() * 1e3);
    }
    double best = (path.front() - p).norm();
    for (std::size_t k = 1; k < path.size(); ++k) {
      const Eigen::Vector3d d = path[k] - path[k - 1];
      const double along = d.squaredNorm() > 0.0
                               ? std::clamp((p - path[k - 1]).dot(d) / d.squaredNorm(), 0.0, 1.0)
                               : 0.0;
      best = std::min(best, (path[k - 1] + along * d - p).norm());
    }
    EXPECT_LT(best, 1.0);
  }
}

TEST(Planner, JointWaypointsTooFastAreRefusedNamingTheSegment) {
  TrajectoryRequest t;
  auto add = [&](double time, model::ServoDegrees s) { t.joint_waypoints.push_back({time, s}); };
  add(0.0, {90, 90, 90, 90, 90, 73});
  add(1.0, {100, 90, 90, 90, 90, 73});
  add(1.1, {170, 90, 90, 90, 90, 73});  // 70 deg in 0.1 s
  auto plan = planner().trajectory(t, home());
  ASSERT_FALSE(plan);
  EXPECT_EQ(plan.error().failure, PlanFailure::kLimitExceeded);
  EXPECT_NE(plan.error().message.find("M1"), std::string::npos) << plan.error().message;
}

// A recording as `braccio record --trajectory` writes it: a move's frames (out from home with
// the gripper opening, back with it closing to its limit, 73), every `every`-th one, with the
// times they played. Made by a planner holding the servos to half their acceleration: a
// recording below the frame rate cannot be replayed exactly, and a curve through it may need
// more than the acceleration it was recorded with.
TrajectoryRequest recording_of_a_move(int every, Interpolation interpolation) {
  const Planner recorded_on(
      arm(), Planner::Options{.servo_frame_s = kServoFrameS, .accel_deg_s2 = 3000.0});
  JointMoveRequest there;
  there.servo_deg = {40.0, 70.0, 110.0, 70.0, 60.0, 20.0};
  there.speed_fraction = 1.0;
  auto out = recorded_on.joint_move(there, home());
  auto back = recorded_on.joint_move(JointMoveRequest{home(), 1.0}, there.servo_deg);
  EXPECT_TRUE(out && back);
  std::vector<model::ServoDegrees> frames = out->frames;
  frames.insert(frames.end(), 10, there.servo_deg);
  frames.insert(frames.end(), back->frames.begin(), back->frames.end());
  frames.insert(frames.end(), 10, home());  // a pause at the gripper's limit
  TrajectoryRequest t;
  t.interpolation = interpolation;
  t.speed_fraction = 1.0;
  t.joint_waypoints.push_back({0.0, home()});
  for (std::size_t k = 0; k < frames.size(); ++k) {
    if ((k + 1) % every == 0 || k + 1 == frames.size())
      t.joint_waypoints.push_back({static_cast<double>(k + 1) * kServoFrameS, frames[k]});
  }
  return t;
}

TEST(Planner, ARecordingAtTheFrameRateReplaysLinearlyAsItsOwnFrames) {
  const TrajectoryRequest t = recording_of_a_move(1, Interpolation::kLinear);
  auto plan = planner().trajectory(t, home());
  ASSERT_TRUE(plan) << plan.error().message;
  const PlanPhase& track = plan->phases.back();
  ASSERT_EQ(track.name, "track");
  ASSERT_EQ(plan->frames.size() - static_cast<std::size_t>(track.first_frame),
            t.joint_waypoints.size() - 1);
  for (std::size_t k = 1; k < t.joint_waypoints.size(); ++k) {
    const model::ServoDegrees& played = plan->frames[track.first_frame + k - 1];
    for (int i = 0; i < 6; ++i)
      EXPECT_NEAR(played[i], t.joint_waypoints[k].servo_deg[i], 1e-9) << "M" << i + 1;
  }
  expect_within_limits(*plan, home());
}

TEST(Planner, AShapePreservingReplayStaysWithinTheRecordingsRangeAndWithinADegreeOfIt) {
  // At 25 Hz, half the frame rate: every other frame is the curve's.
  const TrajectoryRequest t = recording_of_a_move(2, Interpolation::kShapePreserving);
  auto plan = planner().trajectory(t, home());
  ASSERT_TRUE(plan) << plan.error().message;
  const int first = plan->phases.back().first_frame;
  for (std::size_t f = static_cast<std::size_t>(first); f < plan->frames.size(); ++f) {
    const double time_s =
        static_cast<double>(f - static_cast<std::size_t>(first) + 1) * kServoFrameS;
    // The waypoints either side of this frame: it lies between their values, servo by servo,
    // and within a degree of the straight line between them (the recording's own frames).
    std::size_t w = 1;
    while (w + 1 < t.joint_waypoints.size() && t.joint_waypoints[w].time_s < time_s - 1e-9) ++w;
    const JointWaypoint& a = t.joint_waypoints[w - 1];
    const JointWaypoint& b = t.joint_waypoints[w];
    const double u = (time_s - a.time_s) / (b.time_s - a.time_s);
    for (int i = 0; i < 6; ++i) {
      const double v = plan->frames[f][i];
      EXPECT_GE(v, std::min(a.servo_deg[i], b.servo_deg[i]) - 1e-9) << "M" << i + 1 << " at "
                                                                   << time_s;
      EXPECT_LE(v, std::max(a.servo_deg[i], b.servo_deg[i]) + 1e-9) << "M" << i + 1 << " at "
                                                                   << time_s;
      EXPECT_NEAR(v, a.servo_deg[i] + u * (b.servo_deg[i] - a.servo_deg[i]), 1.0)
          << "M" << i + 1 << " at " << time_s;
    }
  }
  expect_within_limits(*plan, home());
}

TEST(Planner,
     ACubicSplineThroughWaypointsAtALimitSwingsPastItAndIsRefusedWhereShapePreservingIsNot) {
  TrajectoryRequest t;
  // The gripper closes to its limit and stays there: a spline overshoots past 73 after the
  // first 73, the shape-preserving curve stays at 73.
  for (auto [time, m6] : {std::pair{0.0, 20.0}, {0.4, 73.0}, {0.8, 73.0}, {1.2, 73.0}})
    t.joint_waypoints.push_back({time, {90, 90, 90, 90, 90, m6}});
  t.speed_fraction = 1.0;
  t.interpolation = Interpolation::kCubicSpline;
  auto cubic = planner().trajectory(t, home());
  ASSERT_FALSE(cubic);
  EXPECT_NE(cubic.error().message.find("M6"), std::string::npos) << cubic.error().message;
  t.interpolation = Interpolation::kShapePreserving;
  auto shape = planner().trajectory(t, home());
  ASSERT_TRUE(shape) << shape.error().message;
  for (const model::ServoDegrees& f : shape->frames) EXPECT_LE(f[5], 73.0);
  EXPECT_EQ(shape->frames.back()[5], 73.0);
}

// --- Numbers that once got around the limits or crashed the planner -------------------------

TEST(Planner, AWaypointWhoseSquareOverflowsIsOutsideTheWorkspaceBox) {
  TrajectoryRequest t;
  t.waypoints_m = {{0.150, 0.0, 0.150}, {1e305, 1e305, 0.150}, {0.150, 0.060, 0.150}};
  auto plan = planner().trajectory(t, home());
  ASSERT_FALSE(plan);
  EXPECT_EQ(plan.error().failure, PlanFailure::kOutsideWorkspace) << plan.error().message;
  EXPECT_EQ(plan.error().field, "trajectory.waypoints[1]");
  EXPECT_NE(plan.error().message.find("bounding box"), std::string::npos) << plan.error().message;
  PickPlaceRequest m;
  m.p_pick_m = {-0.130, -0.130, 0.020};
  m.p_place_m = {-0.130, 1e300, 0.020};
  auto pp = planner().pick_place(m, home(), std::nullopt);
  ASSERT_FALSE(pp);
  EXPECT_EQ(pp.error().field, "pick_place.place");
}

TEST(Planner, ASpeedFractionBelowTheMinimumIsRefusedNotPlannedInOneFrame) {
  JointMoveRequest m;
  m.servo_deg = {20.0, 60.0, 120.0, 60.0, 90.0, 40.0};
  for (double tiny : {1e-15, 1e-6, 0.009}) {
    m.speed_fraction = tiny;
    auto plan = planner().joint_move(m, home());
    ASSERT_FALSE(plan) << tiny << " gave " << plan->frames.size() << " frames";
    EXPECT_EQ(plan.error().failure, PlanFailure::kInvalidArgument);
    EXPECT_EQ(plan.error().field, "joint_move.speed_fraction");
    EXPECT_NE(plan.error().message.find("0.01..1"), std::string::npos) << plan.error().message;
  }
  // At the minimum the move takes as long as the speed says: M1's 70 deg at 1 % of its speed.
  m.speed_fraction = Planner::kMinSpeedFraction;
  auto slow = planner().joint_move(m, home());
  ASSERT_TRUE(slow) << slow.error().message;
  EXPECT_GE(slow->duration_s(), 70.0 / (0.01 * planner().limits().max_speed_deg_s[0]) - 1e-9);
  expect_within_limits(*slow, home());
}

TEST(Planner, ATinyGripperSpeedCapIsRefused) {
  TrajectoryRequest t;
  t.waypoints_m = {{0.150, -0.080, 0.120}, {0.200, -0.020, 0.090}};
  t.max_speed_m_s = 1e-12;
  auto plan = planner().trajectory(t, home());
  ASSERT_FALSE(plan);
  EXPECT_EQ(plan.error().field, "trajectory.max_speed_mm_s");
}

TEST(Planner, ABoxYawOutsideOneTurnEitherWayIsRefused) {
  for (const double yaw_deg : {361.0, -361.0, 1e308}) {
    PickPlaceRequest r;
    r.p_pick_m = {0.160, -0.200, 0.020};
    r.p_place_m = {0.200, 0.060, 0.020};
    r.object = ObjectKind::kBox;
    r.object_yaw_rad = yaw_deg * M_PI / 180.0;
    auto plan = planner().pick_place(r, home(), std::nullopt);
    ASSERT_FALSE(plan) << yaw_deg;
    EXPECT_EQ(plan.error().field, "pick_place.object_yaw_deg");
    EXPECT_NE(plan.error().message.find("-360..360"), std::string::npos) << plan.error().message;
  }
}

TEST(Planner, NoPlanIsLongerThanTheMaximumJobDuration) {
  Planner::Options o;
  o.servo_frame_s = 0.02;
  o.max_job_duration_s = 2.0;
  const Planner short_planner(arm(), o);
  JointMoveRequest m;
  m.servo_deg = {20.0, 60.0, 120.0, 60.0, 90.0, 40.0};
  m.speed_fraction = 0.05;  // M1's 70 deg at 15 deg/s: about 5 s
  auto plan = short_planner.joint_move(m, home());
  ASSERT_FALSE(plan);
  EXPECT_EQ(plan.error().failure, PlanFailure::kLimitExceeded);
  EXPECT_NE(plan.error().message.find("limits.max_job_duration_s"), std::string::npos)
      << plan.error().message;
  m.speed_fraction = 1.0;
  EXPECT_TRUE(short_planner.joint_move(m, home()));
  // Joint waypoints at absurd times: refused before any frame is counted in an int.
  TrajectoryRequest t;
  t.joint_waypoints = {{0.0, {90, 90, 90, 90, 90, 73}}, {1e300, {100, 90, 90, 90, 90, 73}}};
  auto tp = planner().trajectory(t, home());
  ASSERT_FALSE(tp);
  EXPECT_EQ(tp.error().failure, PlanFailure::kLimitExceeded);
  EXPECT_EQ(tp.error().field, "trajectory.joint_waypoints[1].time_s");
  // A default speed fraction below the minimum cannot be configured.
  o.default_speed_fraction = 1e-15;
  EXPECT_THROW(Planner(arm(), o), std::invalid_argument);
}

TEST(Spline, InterpolatesItsPointsWithCentripetalBreaks) {
  std::vector<Eigen::Vector3d> pts{{0, 0, 0}, {4, 0, 0}, {4, 9, 0}, {0, 9, 1}};
  CubicSplineCurve c(pts);
  ASSERT_EQ(c.breaks().size(), 4u);
  EXPECT_DOUBLE_EQ(c.breaks()[1], 2.0);  // sqrt(4)
  EXPECT_DOUBLE_EQ(c.breaks()[2], 5.0);  // + sqrt(9)
  for (std::size_t i = 0; i < pts.size(); ++i) EXPECT_LT((c(c.breaks()[i]) - pts[i]).norm(), 1e-9);
  EXPECT_THROW(CubicSplineCurve({{0, 0, 0}, {0, 0, 0}}), std::invalid_argument);
  // Chords that overflow are refused, not solved.
  EXPECT_THROW(CubicSplineCurve({{0, 0, 0}, {1e300, 1e300, 0}, {0, 1, 0}}), std::invalid_argument);
}

}  // namespace
}  // namespace braccio::gateway
