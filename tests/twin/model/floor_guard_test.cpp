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

// A hand pointing (almost) straight down, `tilt` off the vertical in the arm plane, with the
// wrist pitch at `wrist`, its shoulder chosen (by bisection on the forward kinematics) so that
// `height(q)` is `target` (metres). The elbow makes up the rest: shoulder + elbow + wrist pitch
// = 180 deg - tilt. Lower shoulder angles lift the hand, so height falls as the shoulder grows.
template <typename Height>
JointPositions hand_down_at(double tilt, double wrist, double target, Height height) {
  auto pose = [&](double shoulder) {
    JointPositions q = braccio().home();
    q[kShoulder] = shoulder;
    q[kElbow] = kPi - tilt - wrist - shoulder;
    q[kWristPitch] = wrist;
    return q;
  };
  double lo = 0.0, hi = deg_to_rad(60);
  for (int i = 0; i < 100; ++i) {
    const double mid = 0.5 * (lo + hi);
    (height(pose(mid)) > target ? lo : hi) = mid;
  }
  return pose(0.5 * (lo + hi));
}

double centre_z(const JointPositions& q) {
  return gripper_centre_pose(braccio(), q).translation().z();
}

/// The lowest point of every collision shape of the finger pads (the fingertips, pointing down).
double fingertips_z(const JointPositions& q) {
  const auto X_WL = forward_kinematics(braccio(), q);
  double lowest = 1e9;
  for (const char* name : {"finger_left", "finger_right"}) {
    const int link = braccio().link_index(name);
    for (const Shape& shape : braccio().links()[link].shapes)
      lowest = std::min(lowest, lowest_point_z(shape, X_WL[link] * shape.X_LS));
  }
  return lowest;
}

/// The lowest point of everything the guard checks except the fingers (every other link's
/// shapes that is not exempt, and the gripper centre).
double lowest_but_fingers_z(const JointPositions& q) {
  const auto X_WL = forward_kinematics(braccio(), q);
  const FloorGuardSpec& guard = braccio().floor_guard();
  double lowest = X_WL[braccio().gripper_centre_link()].translation().z();
  for (std::size_t i = 0; i < braccio().links().size(); ++i) {
    const int link = static_cast<int>(i);
    const std::string& name = braccio().links()[i].name;
    if (name == "finger_left" || name == "finger_right") continue;
    if (std::find(guard.exempt_links.begin(), guard.exempt_links.end(), link) !=
        guard.exempt_links.end())
      continue;
    for (const Shape& shape : braccio().links()[i].shapes)
      lowest = std::min(lowest, lowest_point_z(shape, X_WL[i] * shape.X_LS));
  }
  return lowest;
}

bool finger(int link) {
  return link == braccio().link_index("finger_left") ||
         link == braccio().link_index("finger_right");
}

TEST(FloorGuard, RefusesTheGripperWithinTheMarginLikeTheLabReportsRescue) {
  // Pointing down, the fingertips are 12 mm beyond the gripper centre: a centre 14 mm above
  // the table puts them 2 mm up, under the 3 mm margin, where the lab report's rescue (which
  // checks the centre alone) would let them through. Straight down with the centre 14 mm up
  // needs the wrist past its 90 deg, so the hand is 2 deg off the vertical (the fingertips
  // then reach 0.3 mm lower), the wrist pitch just inside its limit.
  const JointPositions q = hand_down_at(deg_to_rad(2.1), deg_to_rad(89.9), 0.014,
                                        [](const JointPositions& p) { return centre_z(p); });
  EXPECT_FALSE(check_joint_limits(braccio(), q)) << *check_joint_limits(braccio(), q);
  EXPECT_NEAR(m_to_mm(centre_z(q)), 14.0, 1e-6);
  const double tips_z = fingertips_z(q);
  EXPECT_GT(m_to_mm(tips_z), 1.5);
  EXPECT_LT(m_to_mm(tips_z), 2.0);
  EXPECT_GT(lowest_but_fingers_z(q), 0.003) << "only the fingers should be within the margin";
  const auto violation = check_floor(braccio(), q);
  ASSERT_TRUE(violation);
  EXPECT_TRUE(finger(violation->link)) << violation->message;
  for (int link : violation->links) EXPECT_TRUE(finger(link)) << violation->message;
  EXPECT_NEAR(violation->lowest_z, tips_z, 1e-12);
  EXPECT_NEAR(violation->allowed_z, 0.003, 1e-12);
}

// The margin is part of the comparison: a fingertip above the table but within the 3 mm margin
// is refused (the guard without its margin would pass it), one just above the margin passes.
TEST(FloorGuard, TheMarginIsKeptNotJustTheTableTop) {
  ASSERT_NEAR(braccio().floor_guard().table_z, 0.0, 1e-12);
  ASSERT_NEAR(braccio().floor_guard().margin, 0.003, 1e-12);
  const double tilt = deg_to_rad(5), wrist = deg_to_rad(89.9);
  for (const double tips_mm : {0.5, 1.5, 2.9}) {
    const JointPositions q = hand_down_at(tilt, wrist, tips_mm * 1e-3, fingertips_z);
    EXPECT_FALSE(check_joint_limits(braccio(), q));
    ASSERT_NEAR(m_to_mm(fingertips_z(q)), tips_mm, 1e-6);
    ASSERT_GT(lowest_but_fingers_z(q), 0.003);
    const auto violation = check_floor(braccio(), q);
    ASSERT_TRUE(violation) << "fingertips " << tips_mm << " mm above the table, within the margin";
    EXPECT_TRUE(finger(violation->link)) << violation->message;
    EXPECT_NEAR(m_to_mm(violation->lowest_z), tips_mm, 1e-6);
  }
  for (const double tips_mm : {3.1, 4.0}) {
    const JointPositions q = hand_down_at(tilt, wrist, tips_mm * 1e-3, fingertips_z);
    EXPECT_FALSE(check_joint_limits(braccio(), q));
    ASSERT_NEAR(m_to_mm(fingertips_z(q)), tips_mm, 1e-6);
    const auto violation = check_floor(braccio(), q);
    EXPECT_FALSE(violation) << "fingertips " << tips_mm
                            << " mm above the table, above the margin: " << violation->message;
  }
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
