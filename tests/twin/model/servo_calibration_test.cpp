#include "braccio/model/servo_calibration.hpp"

#include <gtest/gtest.h>

#include <limits>

#include "braccio/model/forward_kinematics.hpp"
#include "braccio/model/units.hpp"
#include "test_model.hpp"

namespace braccio::model {
namespace {

using testing::braccio;

TEST(ServoCalibration, Servo90IsStraightUp) {
  const auto q = servo_to_joints(braccio(), {90, 90, 90, 90, 90, 73});
  ASSERT_TRUE(q) << q.error();
  EXPECT_TRUE(q->isZero(1e-15)) << q->transpose();
}

TEST(ServoCalibration, GripperServoDegreesToFingerOpening) {
  const auto open = servo_to_joints(braccio(), {90, 90, 90, 90, 90, 10});
  ASSERT_TRUE(open);
  EXPECT_NEAR(2 * (*open)[kGripper], 0.090, 1e-12);  // 90 mm between the fingers
  const auto half = servo_to_joints(braccio(), {90, 90, 90, 90, 90, 41.5});
  ASSERT_TRUE(half);
  EXPECT_NEAR(2 * (*half)[kGripper], 0.045, 1e-12);
}

TEST(ServoCalibration, BaseServoTurnsClockwiseSeenFromAbove) {
  // Shoulder tipped forward so the gripper leaves the axis; M1 = 0, 90, 180 point it to +y, +x,
  // -y: clockwise as M1 grows (the lab report: the base's engraved scale runs the other way).
  const auto direction = [](double m1) {
    const JointPositions q = *servo_to_joints(braccio(), {m1, 135, 90, 90, 90, 73});
    const Eigen::Vector3d p = gripper_centre_pose(braccio(), q).translation();
    return Eigen::Vector2d(p.x(), p.y()).normalized();
  };
  EXPECT_TRUE(direction(0).isApprox(Eigen::Vector2d(0, 1), 1e-12));
  EXPECT_TRUE(direction(90).isApprox(Eigen::Vector2d(1, 0), 1e-12));
  EXPECT_TRUE(direction(180).isApprox(Eigen::Vector2d(0, -1), 1e-12));
}

TEST(ServoCalibration, ShoulderServoAbove90TipsTheArmForward) {
  const JointPositions q = *servo_to_joints(braccio(), {90, 135, 90, 90, 90, 73});
  const Eigen::Vector3d p = gripper_centre_pose(braccio(), q).translation();
  // 435 mm from the shoulder axis, tipped 45 degrees towards +x.
  EXPECT_NEAR(p.x(), 0.435 * std::sqrt(0.5), 1e-12);
  EXPECT_NEAR(p.z(), 0.070 + 0.435 * std::sqrt(0.5), 1e-12);
}

TEST(ServoCalibration, RoundTripsThroughJointPositions) {
  const ServoDegrees servo{12.5, 33, 170, 1, 179.75, 55};
  const auto q = servo_to_joints(braccio(), servo);
  ASSERT_TRUE(q);
  const ServoDegrees back = joints_to_servo(braccio(), *q);
  for (size_t i = 0; i < servo.size(); ++i) EXPECT_NEAR(back[i], servo[i], 1e-12) << i;
}

TEST(ServoCalibration, RefusesOutOfRangeAndNonFiniteServoAngles) {
  const auto high = servo_to_joints(braccio(), {90, 170, 90, 90, 90, 73});
  ASSERT_FALSE(high);
  EXPECT_EQ(high.error(), "M2 (shoulder) = 170 deg is outside 15..165 deg");
  const auto open_too_far = servo_to_joints(braccio(), {90, 90, 90, 90, 90, 5});
  ASSERT_FALSE(open_too_far);
  EXPECT_EQ(open_too_far.error(), "M6 (gripper) = 5 deg is outside 10..73 deg");
  const auto nan =
      servo_to_joints(braccio(), {90, 90, std::numeric_limits<double>::quiet_NaN(), 90, 90, 73});
  ASSERT_FALSE(nan);
  EXPECT_NE(nan.error().find("M3 (elbow) is nan"), std::string::npos) << nan.error();
}

TEST(ServoCalibration, CheckJointLimitsNamesTheJointInServoDegrees) {
  JointPositions q = JointPositions::Zero();
  q[kElbow] = deg_to_rad(100);
  const auto why = check_joint_limits(braccio(), q);
  ASSERT_TRUE(why);
  EXPECT_EQ(*why, "joint elbow (M3) at servo 190 deg is outside 0..180 deg");
  EXPECT_FALSE(check_joint_limits(braccio(), JointPositions::Zero()));
}

}  // namespace
}  // namespace braccio::model
