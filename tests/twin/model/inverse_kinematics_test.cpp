#include "braccio/model/inverse_kinematics.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "braccio/model/floor_guard.hpp"
#include "braccio/model/forward_kinematics.hpp"
#include "braccio/model/lab_report_convention.hpp"
#include "braccio/model/servo_calibration.hpp"
#include "braccio/model/units.hpp"
#include "ik_test_support.hpp"
#include "test_model.hpp"

namespace braccio::model {
namespace {

using testing::braccio;
using testing::mm;

IkResult solve(const Eigen::Vector3d& p, IkStrategy strategy, bool check_floor = false) {
  IkRequest request;
  request.p_WG = p;
  request.strategy = strategy;
  request.check_floor = check_floor;
  return solve_ik(braccio(), request);
}

double fk_error_mm(const Eigen::Vector3d& p, const JointPositions& q) {
  return m_to_mm((gripper_centre_pose(braccio(), q).translation() - p).norm());
}

TEST(InverseKinematics, LabReportSweepReproducesTheLabReportsWorkedExample) {
  // Chapter 4.4.2: the lab report prints its IK's logical degrees truncated to whole degrees.
  const struct {
    Eigen::Vector3d target;
    LabReportDegrees lab_report;
  } rows[] = {{mm(-130, -130, 10), {135, 93, 179, 160}},
              {mm(-130, 130, 10), {44, 93, 179, 160}},
              {mm(160, -200, 10), {38, 46, 56, 1}}};
  for (const auto& row : rows) {
    const IkResult result = solve(row.target, IkStrategy::kLabReportSweep);
    ASSERT_TRUE(result) << result.error().message;
    EXPECT_LT(fk_error_mm(row.target, result->q), 1e-9);
    const LabReportDegrees logical = to_lab_report_degrees(braccio(), result->q);
    for (size_t i = 0; i < 4; ++i) {
      const bool place_base = row.target.y() > 0 && i == 0;
      if (place_base) {
        // The one that differs: the place point's base angle is atan2(130, -130) - 180 + 90 =
        // exactly 45 degrees. The lab report prints 44 because MATLAB's floating-point result is
        // 44.99999999999999 and the lab report truncates; ours is 45 to rounding either way.
        EXPECT_NEAR(logical[i], 45.0, 1e-12);
      } else {
        EXPECT_EQ(std::trunc(logical[i]), row.lab_report[i]) << "joint " << i << ": " << logical[i];
      }
    }
  }
}

TEST(InverseKinematics, LabReportsWorkedExampleApproachAngles) {
  // Both pick points are solved behind the base (the flip) at phi = 254 degrees; pick2 in
  // front at phi = -75.
  const IkResult pick = solve(mm(-130, -130, 10), IkStrategy::kLabReportSweep);
  ASSERT_TRUE(pick);
  EXPECT_TRUE(pick->base_flipped);
  EXPECT_NEAR(rad_to_deg(pick->approach_angle), 254.0, 1e-9);
  EXPECT_EQ(pick->branch, ElbowBranch::kLabReport);
  const IkResult pick2 = solve(mm(160, -200, 10), IkStrategy::kLabReportSweep);
  ASSERT_TRUE(pick2);
  EXPECT_FALSE(pick2->base_flipped);
  EXPECT_NEAR(rad_to_deg(pick2->approach_angle), -75.0, 1e-9);
}

TEST(InverseKinematics, Refuses500_0_0WithItsReason) {
  const IkResult result = solve(mm(500, 0, 0), IkStrategy::kTopDown);
  ASSERT_FALSE(result);
  EXPECT_EQ(result.error().reason, IkFailureReason::kOutsideWorkspace);
  EXPECT_EQ(result.error().message,
            "target (500, 0, 0) mm is outside the workspace: 500 mm from the base, the radius "
            "is 400 mm");
  // Without the workspace check the closed form itself says why.
  IkRequest request;
  request.p_WG = mm(500, 0, 0);
  request.check_workspace = false;
  const IkResult beyond = solve_ik(braccio(), request);
  ASSERT_FALSE(beyond);
  EXPECT_EQ(beyond.error().reason, IkFailureReason::kBeyondReach);
  EXPECT_NE(beyond.error().message.find("reaches 435 mm"), std::string::npos)
      << beyond.error().message;
  request.strategy = IkStrategy::kLabReportSweep;
  EXPECT_EQ(solve_ik(braccio(), request).error().reason, IkFailureReason::kBeyondReach);
}

TEST(InverseKinematics, RefusesNonFiniteInputWithAMessage) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  for (IkStrategy strategy : {IkStrategy::kTopDown, IkStrategy::kLabReportSweep}) {
    const IkResult x = solve(Eigen::Vector3d(nan, 0.1, 0.1), strategy);
    ASSERT_FALSE(x);
    EXPECT_EQ(x.error().reason, IkFailureReason::kNonFiniteInput);
    EXPECT_NE(x.error().message.find("target x is not a finite number"), std::string::npos)
        << x.error().message;
    const IkResult z = solve(Eigen::Vector3d(0.2, 0.1, inf), strategy);
    ASSERT_FALSE(z);
    EXPECT_NE(z.error().message.find("target z"), std::string::npos);
  }
  IkRequest request;
  request.p_WG = mm(200, 0, 50);
  request.wrist_roll = nan;
  EXPECT_EQ(solve_ik(braccio(), request).error().reason, IkFailureReason::kNonFiniteInput);
}

TEST(InverseKinematics, TopDownPointsStraightDownWhereItCan) {
  // With the wrist's 90 degrees either way, straight down needs the forearm at or below the
  // horizontal, so the wrist no higher than the elbow: only near the table, 130..200 mm out.
  const Eigen::Vector3d target = mm(160, 30, 2);
  const IkResult result = solve(target, IkStrategy::kTopDown);
  ASSERT_TRUE(result) << result.error().message;
  EXPECT_LT(fk_error_mm(target, result->q), 1e-9);
  EXPECT_NEAR(result->approach_angle, -kPi / 2, 1e-12);
  const Eigen::Vector3d hand = gripper_centre_pose(braccio(), result->q).linear().col(2);
  EXPECT_TRUE(hand.isApprox(Eigen::Vector3d(0, 0, -1), 1e-12)) << hand.transpose();
}

TEST(InverseKinematics, TopDownComesAsCloseToDownAsTheLimitsAllow) {
  for (const Eigen::Vector3d& target : {mm(-130, -130, 10), mm(180, 40, 20), mm(250, -100, 150)}) {
    const IkResult result = solve(target, IkStrategy::kTopDown);
    ASSERT_TRUE(result) << result.error().message;
    EXPECT_LT(fk_error_mm(target, result->q), 1e-9);
    const double from_down = std::abs(std::remainder(result->approach_angle + kPi / 2, 2 * kPi));
    const auto dense = testing::dense_best_distance_from_down(braccio(), target, 0.01);
    ASSERT_TRUE(dense);
    EXPECT_LE(from_down, *dense + 1e-12) << target.transpose() * 1e3;
    EXPECT_GT(from_down, deg_to_rad(1.0));
    EXPECT_LT(from_down, *dense + deg_to_rad(0.01));
  }
  // (-130, -130, 10), behind the base: the wrist sits on its limit, 4 degrees from vertical.
  const IkResult behind = solve(mm(-130, -130, 10), IkStrategy::kTopDown);
  EXPECT_NEAR(std::abs(behind->q[kWristPitch]), kPi / 2, 1e-9);
}

TEST(InverseKinematics, TopDownBreaksTiesByTheCurrentPose) {
  // On the y axis the base can be at +90 or, flipped, at -90 degrees, reaching behind: the two
  // are mirror images, equally close to down. The current pose decides.
  const Eigen::Vector3d target = mm(0, 200, 40);
  for (double current_base : {deg_to_rad(80), deg_to_rad(-80)}) {
    IkRequest request;
    request.p_WG = target;
    request.current = braccio().home();
    (*request.current)[kBase] = current_base;
    const IkResult result = solve_ik(braccio(), request);
    ASSERT_TRUE(result) << result.error().message;
    EXPECT_NEAR(result->q[kBase], std::copysign(kPi / 2, current_base), 1e-12);
    EXPECT_EQ(result->base_flipped, current_base < 0);
    EXPECT_LT(fk_error_mm(target, result->q), 1e-9);
  }
}

TEST(InverseKinematics, GivenApproachSolvesAtThatAngle) {
  const IkResult pick = solve(mm(160, -200, 20), IkStrategy::kTopDown);
  ASSERT_TRUE(pick);
  IkRequest place;
  place.p_WG = mm(200, 100, 20);  // in front, as the pick
  place.strategy = IkStrategy::kGivenApproach;
  place.approach_angle = pick->approach_angle;
  const IkResult result = solve_ik(braccio(), place);
  ASSERT_TRUE(result) << result.error().message;
  EXPECT_LT(fk_error_mm(place.p_WG, result->q), 1e-9);
  EXPECT_NEAR(std::remainder(result->approach_angle - pick->approach_angle, 2 * kPi), 0.0, 1e-12);
  // Straight down at 300 mm out is beyond the wrist: refused, naming the angle.
  place.p_WG = mm(300, 0, 20);
  place.approach_angle = -kPi / 2;
  const IkResult refused = solve_ik(braccio(), place);
  ASSERT_FALSE(refused);
  EXPECT_EQ(refused.error().reason, IkFailureReason::kJointLimit);
  EXPECT_NE(refused.error().message.find("at the approach angle -90.00 deg no pose"),
            std::string::npos)
      << refused.error().message;
}

TEST(InverseKinematics, CommonApproachKeepsAHeldObjectsAttitudeFromPickToPlace) {
  // The lab report's second pick point (256 mm out) to a place 209 mm out: top_down alone would
  // tilt the hand 7 degrees differently at the two, and a box would land on its edge.
  std::vector<IkRequest> requests(2);
  requests[0].p_WG = mm(160, -200, 20);
  requests[1].p_WG = mm(200, 60, 20);
  const auto both = solve_ik_common_approach(braccio(), requests);
  ASSERT_TRUE(both) << both.error().message;
  ASSERT_EQ(both->size(), 2u);
  const auto pitch_sum = [](const JointPositions& q) {
    return q[kShoulder] + q[kElbow] + q[kWristPitch];  // the hand's angle from the vertical
  };
  EXPECT_NEAR(pitch_sum((*both)[0].q), pitch_sum((*both)[1].q), 1e-12);
  for (size_t i = 0; i < 2; ++i) {
    EXPECT_LT(fk_error_mm(requests[i].p_WG, (*both)[i].q), 1e-9);
    EXPECT_FALSE(check_joint_limits(braccio(), (*both)[i].q));
  }
  // As close to straight down as both allow: no nearer angle on a fine grid serves both.
  const double from_down = std::abs(std::remainder((*both)[0].approach_angle + kPi / 2, 2 * kPi));
  for (double d = 0.0; d < from_down - 1e-6; d += deg_to_rad(0.01)) {
    for (double phi : {-kPi / 2 + d, -kPi / 2 - d}) {
      bool all = true;
      for (const IkRequest& r : requests) {
        bool any = false;
        for (ElbowBranch b : {ElbowBranch::kLabReport, ElbowBranch::kMirror}) {
          any = any || solve_at_approach_angle(braccio(), r.p_WG, phi, b).has_value();
        }
        all = all && any;
      }
      ASSERT_FALSE(all) << "a nearer common angle: " << rad_to_deg(phi);
    }
  }
  // Behind the base the arm reaches back over itself, which mirrors the hand's tilt: from the
  // same pick no angle serves a place there, and the refusal says so.
  requests[1].p_WG = mm(-130, 200, 20);
  const auto mirrored = solve_ik_common_approach(braccio(), requests);
  ASSERT_FALSE(mirrored);
  EXPECT_EQ(mirrored.error().reason, IkFailureReason::kJointLimit);
  EXPECT_NE(mirrored.error().message.find("not with one approach angle for all"), std::string::npos)
      << mirrored.error().message;
}

TEST(InverseKinematics, CommonApproachFindsAnAngleInsideTheFloorGuardsEdges) {
  // The low target clears the floor guard only for approach angles in about [-23.8, -12.7] deg,
  // and both ends are the guard's edges, not a joint limit's: no candidate angle lies inside,
  // so the common solve once answered "not with one approach angle" for a pair both reachable
  // at -20 deg (found by a random sweep of pairs against a 0.05 deg grid).
  std::vector<IkRequest> requests(2);
  requests[0].p_WG = mm(282, -224, 17);
  requests[1].p_WG = mm(226, -264, 97);
  const auto both = solve_ik_common_approach(braccio(), requests);
  ASSERT_TRUE(both) << both.error().message;
  const double phi = rad_to_deg((*both)[0].approach_angle);
  EXPECT_GT(phi, -24.0);
  EXPECT_LT(phi, -12.5);
  for (size_t i = 0; i < 2; ++i) {
    EXPECT_LT(fk_error_mm(requests[i].p_WG, (*both)[i].q), 1e-9);
    EXPECT_FALSE(check_joint_limits(braccio(), (*both)[i].q));
    EXPECT_FALSE(check_floor(braccio(), (*both)[i].q)) << "target " << i;
  }
  EXPECT_NEAR((*both)[0].approach_angle, (*both)[1].approach_angle, 1e-12);
}

TEST(InverseKinematics, WristRollAndGripperPassThroughAndAreChecked) {
  IkRequest request;
  request.p_WG = mm(200, -50, 30);
  request.wrist_roll = deg_to_rad(30);
  request.gripper = 0.02;
  const IkResult result = solve_ik(braccio(), request);
  ASSERT_TRUE(result) << result.error().message;
  EXPECT_EQ(result->q[kWristRoll], deg_to_rad(30));
  EXPECT_EQ(result->q[kGripper], 0.02);
  request.wrist_roll = deg_to_rad(100);
  const IkResult refused = solve_ik(braccio(), request);
  ASSERT_FALSE(refused);
  EXPECT_EQ(refused.error().reason, IkFailureReason::kJointLimit);
  EXPECT_EQ(refused.error().message,
            "joint wrist_roll (M5) at servo 190 deg is outside 0..180 deg");
}

TEST(InverseKinematics, RefusesATargetOnTheTableWithTheFloorGuard) {
  for (IkStrategy strategy : {IkStrategy::kTopDown, IkStrategy::kLabReportSweep}) {
    const IkResult result = solve(mm(200, 0, 1), strategy, true);
    ASSERT_FALSE(result);
    EXPECT_EQ(result.error().reason, IkFailureReason::kBelowFloor);
    EXPECT_NE(result.error().message.find("floor guard"), std::string::npos)
        << result.error().message;
  }
}

TEST(InverseKinematics, LabReportSweepMovesOnWhenItsFirstSolutionIsUnderTheFloor) {
  // At (-130, -130, 16) mm the sweep's first solution (phi = 253) tips a finger pad's edge
  // under the 3 mm margin; the sweep goes on to the first degree that clears the table.
  const Eigen::Vector3d target = mm(-130, -130, 16);
  const IkResult kinematic = solve(target, IkStrategy::kLabReportSweep, false);
  ASSERT_TRUE(kinematic);
  EXPECT_NEAR(rad_to_deg(kinematic->approach_angle), 253.0, 1e-9);
  EXPECT_TRUE(check_floor(braccio(), kinematic->q));
  const IkResult guarded = solve(target, IkStrategy::kLabReportSweep, true);
  ASSERT_TRUE(guarded) << guarded.error().message;
  EXPECT_GT(guarded->approach_angle, kinematic->approach_angle);
  EXPECT_FALSE(check_floor(braccio(), guarded->q));
  EXPECT_LT(fk_error_mm(target, guarded->q), 1e-9);
}

TEST(InverseKinematics, FkOfIkIsTheTargetOnTheSeeds165MakeWsPoints) {
  const std::vector<Eigen::Vector3d> points = testing::make_ws_points();
  ASSERT_EQ(points.size(), 165u);
  for (IkStrategy strategy : {IkStrategy::kLabReportSweep, IkStrategy::kTopDown}) {
    int failures = 0;
    double worst = 0.0;
    for (const Eigen::Vector3d& p : points) {
      const IkResult result = solve(p, strategy);
      if (!result) {
        ++failures;
        ADD_FAILURE() << "(" << p.transpose() * 1e3 << ") mm: " << result.error().message;
        continue;
      }
      worst = std::max(worst, fk_error_mm(p, result->q));
      EXPECT_FALSE(check_joint_limits(braccio(), result->q));
    }
    EXPECT_EQ(failures, 0);
    EXPECT_LT(worst, 1e-6);
  }
}

}  // namespace
}  // namespace braccio::model
