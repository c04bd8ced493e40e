#include "braccio/model/forward_kinematics.hpp"

#include <gtest/gtest.h>

#include <random>

#include "braccio/model/lab_report_convention.hpp"
#include "braccio/model/units.hpp"
#include "test_model.hpp"

namespace braccio::model {
namespace {

using testing::braccio;

// The lab report's homogeneous transform of one DH row (chapter 2.3, computeT), in millimetres.
Eigen::Matrix4d dh_transform(double d, double theta, double a, double alpha) {
  const double ct = std::cos(theta), st = std::sin(theta);
  const double ca = std::cos(alpha), sa = std::sin(alpha);
  Eigen::Matrix4d T;
  T << ct, -st * ca, st * sa, a * ct,  //
      st, ct * ca, -ct * sa, a * st,   //
      0, sa, ca, d,                    //
      0, 0, 0, 1;
  return T;
}

// The lab report's DH table (braccio-facts.md; AD dBraccioDhParam.mat): d, a, alpha, theta offset.
struct DhRow {
  double d, a, alpha, offset;
};
constexpr DhRow kLabReportDh[5] = {{70, 0, kPi / 2, -kPi / 2},
                                   {0, 125, 0, 0},
                                   {0, 125, 0, -kPi / 2},
                                   {0, 185, 0, -kPi / 2},
                                   {0, 0, kPi / 2, 0}};

Eigen::Matrix4d lab_report_forward(const LabReportDegrees& logical, double theta5) {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  for (size_t i = 0; i < 5; ++i) {
    const double q = i < 4 ? deg_to_rad(logical[i]) : theta5;
    T = T * dh_transform(kLabReportDh[i].d, q + kLabReportDh[i].offset, kLabReportDh[i].a,
                         kLabReportDh[i].alpha);
  }
  return T;
}

TEST(DhTransform, SingleJointTransform) {
  // One row: turn theta about z, move d along z and a along the new x, tilt alpha about x.
  const Eigen::Matrix4d T = dh_transform(70, kPi / 2, 125, kPi / 2);
  const Eigen::Vector4d origin = T * Eigen::Vector4d(0, 0, 0, 1);
  EXPECT_TRUE(origin.isApprox(Eigen::Vector4d(0, 125, 70, 1), 1e-12)) << origin.transpose();
  // x1 = R_z(90) x0 = y0, and z1 = R_z(90) R_x(90) z0 = x0.
  const Eigen::Vector3d x1 = T.block<3, 1>(0, 0), z1 = T.block<3, 1>(0, 2);
  EXPECT_TRUE(x1.isApprox(Eigen::Vector3d(0, 1, 0), 1e-15)) << x1.transpose();
  EXPECT_TRUE(z1.isApprox(Eigen::Vector3d(1, 0, 0), 1e-15)) << z1.transpose();
}

TEST(ForwardKinematics, OneJointAtATime) {
  const ArmModel& model = braccio();
  // Elbow bent 90 degrees forward (servo 180): forearm and hand horizontal along +x at the
  // elbow's height, 70 + 125 mm.
  JointPositions q = JointPositions::Zero();
  q[kElbow] = kPi / 2;
  EXPECT_TRUE(
      gripper_centre_pose(model, q).translation().isApprox(testing::mm(310, 0, 195), 1e-12));
  // Base alone turns every frame about z and moves nothing on the axis.
  q.setZero();
  q[kShoulder] = 0.3;
  const std::vector<Eigen::Isometry3d> before = forward_kinematics(model, q);
  q[kBase] = 0.7;
  const std::vector<Eigen::Isometry3d> after = forward_kinematics(model, q);
  const Eigen::Isometry3d turn(Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitZ()));
  for (size_t i = 0; i < before.size(); ++i) {
    if (i == static_cast<size_t>(model.root_link())) continue;
    EXPECT_TRUE((turn * before[i]).isApprox(after[i], 1e-12)) << model.links()[i].name;
  }
}

TEST(ForwardKinematics, AllServos90IsStraightUpAt505mm) {
  const Eigen::Isometry3d X_WG = gripper_centre_pose(braccio(), braccio().home());
  EXPECT_TRUE(X_WG.translation().isApprox(testing::mm(0, 0, 505), 1e-15))
      << X_WG.translation().transpose();
  EXPECT_TRUE(X_WG.linear().isIdentity(1e-15));
}

TEST(ForwardKinematics, FingertipsAndOpening) {
  const ArmModel& model = braccio();
  JointPositions q = JointPositions::Zero();
  q[kGripper] = 0.045;  // fully open
  const std::vector<Eigen::Isometry3d> X = forward_kinematics(model, q);
  const auto [left, right] = model.fingertip_links();
  // Pads 8 mm thick whose inner faces are 45 mm either side of the centre line; tips 12 mm
  // beyond the gripper centre.
  EXPECT_TRUE(X[static_cast<size_t>(left)].translation().isApprox(testing::mm(0, 49, 517), 1e-12));
  EXPECT_TRUE(
      X[static_cast<size_t>(right)].translation().isApprox(testing::mm(0, -49, 517), 1e-12));
}

TEST(ForwardKinematics, GripperPoseMatchesTheFullChain) {
  std::mt19937_64 rng(7);
  const ArmModel& model = braccio();
  const JointPositions lo = model.lower_limits(), hi = model.upper_limits();
  for (int n = 0; n < 100; ++n) {
    JointPositions q;
    for (int i = 0; i < kJointCount; ++i) {
      q[i] = std::uniform_real_distribution<double>(lo[i], hi[i])(rng);
    }
    const auto X = forward_kinematics(model, q);
    EXPECT_TRUE(X[static_cast<size_t>(model.gripper_centre_link())].isApprox(
        gripper_centre_pose(model, q), 1e-14));
  }
}

TEST(ForwardKinematics, LabReportDhTableAndUrdfChainAgreeOn10000RandomPoses) {
  std::mt19937_64 rng(2022);
  const ArmModel& model = braccio();
  const JointPositions lo = model.lower_limits(), hi = model.upper_limits();
  double worst_mm = 0.0, worst_direction = 0.0;
  for (int n = 0; n < 10000; ++n) {
    JointPositions q;
    for (int i = 0; i < kJointCount; ++i) {
      q[i] = std::uniform_real_distribution<double>(lo[i], hi[i])(rng);
    }
    const Eigen::Matrix4d T = lab_report_forward(to_lab_report_degrees(model, q), q[kWristRoll]);
    const Eigen::Isometry3d X_WG = gripper_centre_pose(model, q);
    worst_mm = std::max(worst_mm, (T.block<3, 1>(0, 3) - m_to_mm(1) * X_WG.translation()).norm());
    // The DH frame 4's x axis is the hand's direction, the URDF gripper frame's z axis. (The
    // lab report's fifth row turns about the pitch axis z4, not the hand's axis, so it is not the
    // wrist roll: only positions and the hand's direction can agree.)
    const Eigen::Matrix4d T4 = lab_report_forward(to_lab_report_degrees(model, q), 0.0) *
                               dh_transform(0, 0, 0, kPi / 2).inverse();
    worst_direction =
        std::max(worst_direction, (T4.block<3, 1>(0, 0) - X_WG.linear().col(2)).norm());
  }
  EXPECT_LT(worst_mm, 1e-9);
  EXPECT_LT(worst_direction, 1e-12);
}

}  // namespace
}  // namespace braccio::model
