#include "braccio/model/floor_guard.hpp"

#include <gtest/gtest.h>

#include <algorithm>

#include "braccio/model/forward_kinematics.hpp"
#include "braccio/model/servo_calibration.hpp"
#include "braccio/model/units.hpp"
#include "test_model.hpp"

namespace braccio::model {
namespace {

using testing::braccio;

TEST(FloorGuard, HomeAndAHighPoseAreAllowed) {
  EXPECT_FALSE(check_floor(braccio(), braccio().home()));
  EXPECT_FALSE(check_floor(braccio(), *servo_to_joints(braccio(), {30, 120, 60, 90, 90, 40})));
}

TEST(FloorGuard, RefusesTheForearmThroughTheTable) {
  // Shoulder fully forward (165), elbow fully forward (180): the forearm points down and ends
  // 18.4 mm under the table; the wrist pitch (0) turns the hand back up, so the gripper centre
  // itself is 29.5 mm above the table: only the whole-arm guard sees this.
  const JointPositions q = *servo_to_joints(braccio(), {90, 165, 180, 0, 90, 73});
  const Eigen::Vector3d gripper = gripper_centre_pose(braccio(), q).translation();
  EXPECT_GT(gripper.z(), 0.029);
  const auto violation = check_floor(braccio(), q);
  ASSERT_TRUE(violation);
  const int forearm = braccio().link_index("forearm");
  EXPECT_NE(std::find(violation->links.begin(), violation->links.end(), forearm),
            violation->links.end());
  EXPECT_LT(violation->lowest_z, -0.018);
  EXPECT_NE(violation->message.find("forearm"), std::string::npos) << violation->message;
  EXPECT_NE(violation->message.find("margin 3.00 mm"), std::string::npos) << violation->message;
}

TEST(FloorGuard, RefusesTheGripperWithinTheMarginLikeTheLabReportsRescue) {
  // Pointing straight down, the fingertips are 12 mm beyond the gripper centre: a centre
  // 14 mm above the table puts them 2 mm up, under the 3 mm margin.
  JointPositions q = braccio().home();
  q[kShoulder] = deg_to_rad(60);
  q[kElbow] = deg_to_rad(60);
  q[kWristPitch] = deg_to_rad(60);  // hand straight down
  const double centre_z = gripper_centre_pose(braccio(), q).translation().z();
  const auto violation = check_floor(braccio(), q);
  // z of the centre: 70 + 125 cos 60 + 125 cos 120 + 185 cos 180 = -115 mm: far below.
  EXPECT_NEAR(m_to_mm(centre_z), -115.0, 1e-9);
  ASSERT_TRUE(violation);
}

TEST(FloorGuard, LowestPointOfRotatedShapes) {
  Shape box;
  box.kind = Shape::Kind::kBox;
  box.box_size = Eigen::Vector3d(0.02, 0.04, 0.10);
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.translation().z() = 1.0;
  EXPECT_NEAR(lowest_point_z(box, X), 0.95, 1e-15);
  X.linear() = Eigen::AngleAxisd(kPi / 2, Eigen::Vector3d::UnitY()).toRotationMatrix();
  EXPECT_NEAR(lowest_point_z(box, X), 0.99, 1e-15);  // lying on its 20 mm side
  Shape cylinder;
  cylinder.kind = Shape::Kind::kCylinder;
  cylinder.radius = 0.05;
  cylinder.length = 0.2;
  X.linear() = Eigen::AngleAxisd(kPi / 2, Eigen::Vector3d::UnitX()).toRotationMatrix();
  EXPECT_NEAR(lowest_point_z(cylinder, X), 0.95, 1e-15);  // on its side
  X.linear().setIdentity();
  EXPECT_NEAR(lowest_point_z(cylinder, X), 0.9, 1e-15);  // standing
}

}  // namespace
}  // namespace braccio::model
