#include "braccio/jobs/job_spec_mapping.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

namespace braccio::gateway {
namespace {

TEST(JobSpecMapping, APickPlaceArrivesInMetresAndRadians) {
  v1::JobSpec spec;
  v1::PickPlace* m = spec.mutable_pick_place();
  m->mutable_pick()->set_x_mm(-130);
  m->mutable_pick()->set_y_mm(-130);
  m->mutable_pick()->set_z_mm(20);
  m->mutable_place()->set_x_mm(200);
  m->mutable_place()->set_y_mm(60);
  m->mutable_place()->set_z_mm(15);
  m->set_object(v1::OBJECT_KIND_BOX);
  m->set_object_yaw_deg(90);
  m->set_approach_height_mm(80);
  m->set_open_width_mm(50);
  m->set_grip_servo_deg(40);
  m->set_speed_fraction(0.5);
  auto r = to_motion_request(spec);
  ASSERT_TRUE(r) << r.error().message();
  const auto* pp = std::get_if<PickPlaceRequest>(&*r);
  ASSERT_NE(pp, nullptr);
  EXPECT_LT((pp->p_pick_m - Eigen::Vector3d(-0.130, -0.130, 0.020)).norm(), 1e-12);
  EXPECT_LT((pp->p_place_m - Eigen::Vector3d(0.200, 0.060, 0.015)).norm(), 1e-12);
  EXPECT_EQ(pp->object, ObjectKind::kBox);
  ASSERT_TRUE(pp->object_yaw_rad);
  EXPECT_NEAR(*pp->object_yaw_rad, M_PI / 2, 1e-12);
  EXPECT_NEAR(pp->approach_height_m, 0.080, 1e-12);
  EXPECT_NEAR(pp->open_width_m, 0.050, 1e-12);
  EXPECT_DOUBLE_EQ(pp->grip_servo_deg, 40.0);
  EXPECT_DOUBLE_EQ(pp->speed_fraction, 0.5);
}

TEST(JobSpecMapping, AnUnsetYawStaysUnset) {
  v1::JobSpec spec;
  spec.mutable_pick_place()->mutable_pick();
  spec.mutable_pick_place()->mutable_place();
  auto r = to_motion_request(spec);
  ASSERT_TRUE(r);
  EXPECT_FALSE(std::get<PickPlaceRequest>(*r).object_yaw_rad);
}

TEST(JobSpecMapping, AMissingOrNonFinitePointNamesItsField) {
  v1::JobSpec spec;
  spec.mutable_pick_place()->mutable_place();
  auto missing = to_motion_request(spec);
  ASSERT_FALSE(missing);
  EXPECT_EQ(missing.error().code(), v1::INVALID_ARGUMENT);
  EXPECT_EQ(missing.error().field(), "pick_place.pick");
  spec.mutable_pick_place()->mutable_pick()->set_y_mm(std::nan(""));
  auto nan = to_motion_request(spec);
  ASSERT_FALSE(nan);
  EXPECT_EQ(nan.error().field(), "pick_place.pick.y_mm");
  EXPECT_NE(nan.error().message().find("NaN"), std::string::npos) << nan.error().message();
  v1::JobSpec traj;
  traj.mutable_trajectory()->add_waypoints();
  traj.mutable_trajectory()->add_waypoints()->set_z_mm(std::numeric_limits<double>::infinity());
  auto inf = to_motion_request(traj);
  ASSERT_FALSE(inf);
  EXPECT_EQ(inf.error().field(), "trajectory.waypoints[1].z_mm");
  EXPECT_NE(inf.error().message().find("infinite"), std::string::npos);
}

TEST(JobSpecMapping, AJointMoveNeedsSixAngles) {
  v1::JobSpec spec;
  for (double d : {90.0, 90.0, 90.0, 90.0}) spec.mutable_joint_move()->add_servo_deg(d);
  auto r = to_motion_request(spec);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code(), v1::INVALID_ARGUMENT);
  EXPECT_EQ(r.error().field(), "joint_move.servo_deg");
  EXPECT_NE(r.error().message().find("expected 6 servo angles M1..M6, got 4"), std::string::npos);
  v1::JobSpec traj;
  auto* w = traj.mutable_trajectory()->add_joint_waypoints();
  for (double d : {90.0, 90.0, 90.0, 90.0, 90.0, 73.0, 10.0}) w->add_servo_deg(d);
  auto t = to_motion_request(traj);
  ASSERT_FALSE(t);
  EXPECT_EQ(t.error().field(), "trajectory.joint_waypoints[0]");
  EXPECT_NE(t.error().message().find("got 7"), std::string::npos);
}

TEST(JobSpecMapping, AnInterpolationArrivesForJointWaypointsAndIsRefusedOtherwise) {
  v1::JobSpec spec;
  auto* w = spec.mutable_trajectory()->add_joint_waypoints();
  for (double d : {90.0, 90.0, 90.0, 90.0, 90.0, 73.0}) w->add_servo_deg(d);
  spec.mutable_trajectory()->set_interpolation(v1::INTERPOLATION_SHAPE_PRESERVING);
  auto r = to_motion_request(spec);
  ASSERT_TRUE(r) << r.error().message();
  EXPECT_EQ(std::get<TrajectoryRequest>(*r).interpolation, Interpolation::kShapePreserving);
  spec.mutable_trajectory()->set_interpolation(static_cast<v1::Interpolation>(9));
  auto unknown = to_motion_request(spec);
  ASSERT_FALSE(unknown);
  EXPECT_EQ(unknown.error().field(), "trajectory.interpolation");
  EXPECT_NE(unknown.error().message().find("9 is not an Interpolation"), std::string::npos)
      << unknown.error().message();
  v1::JobSpec cartesian;
  for (double y : {-20.0, 20.0}) {
    auto* p = cartesian.mutable_trajectory()->add_waypoints();
    p->set_x_mm(150);
    p->set_y_mm(y);
    p->set_z_mm(100);
  }
  cartesian.mutable_trajectory()->set_interpolation(v1::INTERPOLATION_LINEAR);
  auto refused = to_motion_request(cartesian);
  ASSERT_FALSE(refused);
  EXPECT_EQ(refused.error().code(), v1::INVALID_ARGUMENT);
  EXPECT_NE(refused.error().message().find("is for joint_waypoints"), std::string::npos)
      << refused.error().message();
}

TEST(JobSpecMapping, EveryKindMapsAndNoKindIsRefused) {
  v1::JobSpec home;
  home.mutable_home()->set_speed_fraction(0.3);
  auto h = to_motion_request(home);
  ASSERT_TRUE(h);
  EXPECT_DOUBLE_EQ(std::get<HomeRequest>(*h).speed_fraction, 0.3);
  v1::JobSpec grip;
  grip.mutable_gripper()->set_opening_mm(45);
  auto g = to_motion_request(grip);
  ASSERT_TRUE(g);
  EXPECT_NEAR(std::get<GripperRequest>(*g).opening_m, 0.045, 1e-12);
  v1::JobSpec traj;
  v1::Trajectory* t = traj.mutable_trajectory();
  t->add_waypoints()->set_x_mm(100);
  t->set_sample_step_mm(5);
  t->set_max_speed_mm_s(250);
  t->set_wrist_roll_deg(-90);
  auto tr = to_motion_request(traj);
  ASSERT_TRUE(tr);
  const auto& tq = std::get<TrajectoryRequest>(*tr);
  EXPECT_NEAR(tq.waypoints_m[0].x(), 0.100, 1e-12);
  EXPECT_NEAR(tq.sample_step_m, 0.005, 1e-12);
  EXPECT_NEAR(tq.max_speed_m_s, 0.250, 1e-12);
  EXPECT_NEAR(tq.wrist_roll_rad, -M_PI / 2, 1e-12);
  auto none = to_motion_request(v1::JobSpec{});
  ASSERT_FALSE(none);
  EXPECT_EQ(none.error().field(), "spec");
}

// 5e-321 mm/s is 0 m/s in a double, which means "no cap": it stays a speed, for the planner
// to refuse as below its minimum.
TEST(JobSpecMapping, ASpeedCapTooSmallForMetresIsNotNoCap) {
  v1::JobSpec traj;
  traj.mutable_trajectory()->add_waypoints()->set_x_mm(100);
  traj.mutable_trajectory()->set_max_speed_mm_s(5e-321);
  auto tr = to_motion_request(traj);
  ASSERT_TRUE(tr);
  EXPECT_GT(std::get<TrajectoryRequest>(*tr).max_speed_m_s, 0.0);
}

TEST(JobSpecMapping, AnEnumValueTheProtoDoesNotDefineIsRefused) {
  v1::JobSpec spec;
  spec.mutable_pick_place()->mutable_pick();
  spec.mutable_pick_place()->mutable_place();
  spec.mutable_pick_place()->set_object(static_cast<v1::ObjectKind>(99));
  auto r = to_motion_request(spec);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().field(), "pick_place.object");
  EXPECT_NE(r.error().message().find("99"), std::string::npos) << r.error().message();
}

TEST(JobSpecMapping, ALabelIsBoundedInBytes) {
  v1::JobSpec spec;
  spec.mutable_home();
  spec.set_label(std::string(256, 'x'));
  EXPECT_TRUE(to_motion_request(spec));
  spec.set_label(std::string(257, 'x'));
  auto r = to_motion_request(spec);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().field(), "label");
  EXPECT_NE(r.error().message().find("257 bytes"), std::string::npos) << r.error().message();
}

TEST(JobSpecMapping, EveryPlanFailureHasItsErrorCode) {
  EXPECT_EQ(to_error_code(PlanFailure::kInvalidArgument), v1::INVALID_ARGUMENT);
  EXPECT_EQ(to_error_code(PlanFailure::kOutsideWorkspace), v1::OUTSIDE_WORKSPACE);
  EXPECT_EQ(to_error_code(PlanFailure::kBelowFloor), v1::BELOW_FLOOR);
  EXPECT_EQ(to_error_code(PlanFailure::kUnreachable), v1::UNREACHABLE);
  EXPECT_EQ(to_error_code(PlanFailure::kLimitExceeded), v1::LIMIT_EXCEEDED);
  EXPECT_EQ(to_error_code(PlanFailure::kArmState), v1::BACKEND_FAULT);
  const v1::Error e = to_error({PlanFailure::kBelowFloor, "too low", "pick_place.pick"});
  EXPECT_EQ(e.code(), v1::BELOW_FLOOR);
  EXPECT_EQ(e.message(), "too low");
  EXPECT_EQ(e.field(), "pick_place.pick");
}

}  // namespace
}  // namespace braccio::gateway
