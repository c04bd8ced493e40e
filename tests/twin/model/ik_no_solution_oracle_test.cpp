// The IK's "no solution" judged by fk_reach_oracle.hpp, which knows the arm only through
// forward kinematics and the URDF's joint limits: every refusal (beyond reach, joint limit,
// below the floor) is a target the oracle finds no pose for, every solved target one it finds
// a pose for, and the two agree either side of the edges of what the arm can reach. The slow
// sweep (ik_no_solution_oracle_sweep_test.cpp) does the same on many more targets.

#include <gtest/gtest.h>

#include <random>

#include "braccio/model/inverse_kinematics.hpp"
#include "braccio/model/workspace.hpp"
#include "fk_reach_oracle.hpp"
#include "ik_oracle_checks.hpp"
#include "ik_test_support.hpp"
#include "test_model.hpp"

namespace braccio::model {
namespace {

using testing::braccio;
using testing::expect_agreement;
using testing::FkReachOracle;
using testing::mm;
using testing::ReachQuery;
using testing::solve_kinematics;

const FkReachOracle& oracle() {
  static const FkReachOracle instance(braccio());
  return instance;
}

// A coarser grid for the floor search, which runs it at every approach angle.
const FkReachOracle& coarse_oracle() {
  static const FkReachOracle instance(braccio(), 5, 2);
  return instance;
}

ReachQuery at(const Eigen::Vector3d& p, std::optional<double> approach_angle = std::nullopt) {
  ReachQuery query;
  query.p_WG = p;
  query.approach_angle = approach_angle;
  return query;
}

void expect_within_limits(const JointPositions& q) {
  for (int i = 0; i < kJointCount; ++i) {
    EXPECT_GE(q[i], braccio().actuated_joint(i).lower) << "joint " << i;
    EXPECT_LE(q[i], braccio().actuated_joint(i).upper) << "joint " << i;
  }
}

TEST(IkNoSolutionOracle, ReadsTheApproachAngleAsTheIkDocumentsIt) {
  // Straight up is phi = 90 deg whatever the base; the shoulder tipped 30 deg forward with the
  // base turned to +y points the hand 60 deg above the forward direction (+y).
  JointPositions q = braccio().home();
  EXPECT_NEAR(rad_to_deg(oracle().approach_angle_of(q)), 90.0, 1e-9);
  q[kBase] = deg_to_rad(90);
  q[kShoulder] = deg_to_rad(30);
  EXPECT_NEAR(rad_to_deg(oracle().approach_angle_of(q)), 60.0, 1e-9);
  EXPECT_GT(gripper_centre_pose(braccio(), q).translation().y(), 0.1);
  // Elbow and wrist each folded 90 deg forward: the hand points straight down, phi -90.
  q[kShoulder] = 0.0;
  q[kElbow] = deg_to_rad(90);
  q[kWristPitch] = deg_to_rad(90);
  EXPECT_NEAR(rad_to_deg(oracle().approach_angle_of(q)), -90.0, 1e-9);
  // The elbow folded back instead: the hand points away from the forward direction, phi 180.
  q[kElbow] = deg_to_rad(-90);
  q[kWristPitch] = 0.0;
  EXPECT_NEAR(std::abs(rad_to_deg(oracle().approach_angle_of(q))), 180.0, 1e-9);
}

TEST(IkNoSolutionOracle, FindsAPoseForEveryMakeWsPointTheIkSolves) {
  const std::vector<Eigen::Vector3d> points = testing::make_ws_points();
  for (size_t i = 0; i < points.size(); ++i) {
    const Eigen::Vector3d& p = points[i];
    const IkResult ik = solve_kinematics(p);
    ASSERT_TRUE(ik) << ik.error().message;
    const testing::Reach anywhere = oracle().find(at(p));
    ASSERT_TRUE(anywhere.q) << testing::describe(p, std::nullopt) << ": closest "
                            << m_to_mm(anywhere.best_error) << " mm";
    expect_within_limits(*anywhere.q);
    EXPECT_LT((gripper_centre_pose(braccio(), *anywhere.q).translation() - p).norm(), 1e-9);
    // And at the approach angle the IK chose (every third point: the fast test's budget).
    if (i % 3 != 0) continue;
    const testing::Reach at_ik_angle = oracle().find(at(p, ik->approach_angle));
    ASSERT_TRUE(at_ik_angle.q) << testing::describe(p, ik->approach_angle);
    EXPECT_NEAR(
        std::remainder(oracle().approach_angle_of(*at_ik_angle.q) - ik->approach_angle, 2 * kPi),
        0.0, 1e-8);
  }
}

TEST(IkNoSolutionOracle, FindsNoPoseBeyondReach) {
  // The stretched arm, as the forward kinematics puts it: home's gripper centre above the
  // shoulder axis. Targets 1 to 40 mm farther than that from the shoulder.
  const Eigen::Vector3d shoulder =
      forward_kinematics(
          braccio(),
          braccio().home())[static_cast<size_t>(braccio().actuated_joint(kShoulder).child_link)]
          .translation();
  const double stretched =
      (gripper_centre_pose(braccio(), braccio().home()).translation() - shoulder).norm();
  std::mt19937_64 rng(21);
  std::normal_distribution<double> gaussian;
  std::uniform_real_distribution<double> beyond(0.001, 0.040);
  for (int i = 0; i < 12; ++i) {
    const Eigen::Vector3d direction =
        Eigen::Vector3d(gaussian(rng), gaussian(rng), gaussian(rng)).normalized();
    const Eigen::Vector3d p = shoulder + (stretched + beyond(rng)) * direction;
    const IkResult ik = solve_kinematics(p);
    ASSERT_FALSE(ik) << testing::describe(p, std::nullopt);
    EXPECT_EQ(ik.error().reason, IkFailureReason::kBeyondReach) << ik.error().message;
    const testing::Reach reach = oracle().find(at(p));
    EXPECT_FALSE(reach.q) << testing::describe(p, std::nullopt);
    EXPECT_GT(reach.best_error, 0.0009) << testing::describe(p, std::nullopt);
  }
}

TEST(IkNoSolutionOracle, OutsideTheWorkspaceTheArmDecidesWhatTheIkCouldReach) {
  // The workspace is the lab report's policy: some points outside it the arm reaches (straight
  // up, inside the cylinder, under the table), some it does not. The IK refuses all of them as
  // outside; without that check its answer is the oracle's.
  int reachable = 0, unreachable = 0;
  for (const Eigen::Vector3d& p : {mm(0, 0, 505), mm(500, 0, 0), mm(0, 0, 515), mm(80, 40, 150),
                                   mm(30, 0, 210), mm(200, 0, -5), mm(-250, 300, 100)}) {
    IkRequest request;
    request.p_WG = p;
    const IkResult policy = solve_ik(braccio(), request);
    ASSERT_FALSE(policy);
    EXPECT_EQ(policy.error().reason, IkFailureReason::kOutsideWorkspace);
    (expect_agreement(oracle(), p) ? reachable : unreachable) += 1;
  }
  EXPECT_GT(reachable, 0);
  EXPECT_GT(unreachable, 0);
}

TEST(IkNoSolutionOracle, FindsNoPoseWhereTheIkNamesAJointLimit) {
  // Workspace points the IK refuses at any approach angle, then at a given one.
  const Workspace& ws = braccio().workspace();
  std::mt19937_64 rng(8);
  std::uniform_real_distribution<double> xy(-ws.radius, ws.radius), z(0.0, ws.radius),
      phi(-kPi, kPi);
  int any_angle = 0, given_angle = 0;
  for (int i = 0; i < 200000 && (any_angle < 8 || given_angle < 8); ++i) {
    const Eigen::Vector3d p(xy(rng), xy(rng), z(rng));
    if (!inside_workspace(ws, p)) continue;
    const std::optional<double> approach =
        any_angle < 8 ? std::nullopt : std::optional<double>(phi(rng));
    const IkResult ik = solve_kinematics(p, approach);
    if (ik || ik.error().reason != IkFailureReason::kJointLimit) continue;
    ++(approach ? given_angle : any_angle);
    const testing::Reach reach = oracle().find(at(p, approach));
    EXPECT_FALSE(reach.q) << testing::describe(p, approach) << ": " << ik.error().message;
  }
  EXPECT_EQ(any_angle, 8);
  EXPECT_EQ(given_angle, 8);
  // The README's example: straight down 300 mm out is beyond the wrist.
  EXPECT_FALSE(solve_kinematics(mm(300, 0, 20), -kPi / 2));
  EXPECT_FALSE(oracle().find(at(mm(300, 0, 20), -kPi / 2)).q);
  EXPECT_TRUE(oracle().find(at(mm(300, 0, 20))).q);
}

TEST(IkNoSolutionOracle, FindsNoPoseClearOfTheFloorWhereTheIkNamesTheFloor) {
  // Targets just above the floor guard's margin: the IK refuses some for the floor (every
  // pose would put a finger or the hand under it) and solves others; the oracle, with its own
  // reading of the guard, finds a clear pose for exactly the second kind.
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> xy(-0.42, 0.42), z(0.003, 0.03);
  int below = 0, solved = 0;
  for (int i = 0; i < 5000 && (below < 2 || solved < 2); ++i) {
    const Eigen::Vector3d p(xy(rng), xy(rng), z(rng));
    IkRequest request;
    request.p_WG = p;
    const IkResult ik = solve_ik(braccio(), request);
    if (ik && solved < 2) {
      ++solved;
      EXPECT_TRUE(testing::clear_of_floor(braccio(), ik->q)) << testing::describe(p, std::nullopt);
      EXPECT_TRUE(testing::find_clear_of_floor(braccio(), coarse_oracle(), at(p), 2.0))
          << testing::describe(p, std::nullopt);
    } else if (!ik && ik.error().reason == IkFailureReason::kBelowFloor && below < 2) {
      ++below;
      EXPECT_FALSE(testing::find_clear_of_floor(braccio(), coarse_oracle(), at(p), 2.0))
          << testing::describe(p, std::nullopt) << ": " << ik.error().message;
      EXPECT_TRUE(oracle().find(at(p)).q) << "the floor, not the kinematics, refuses it";
    }
  }
  EXPECT_EQ(below, 2);
  EXPECT_EQ(solved, 2);
}

TEST(IkNoSolutionOracle, TopDownFindsTheClearPoseBetweenItsCandidateAngles) {
  // Found by the slow sweep: every angle top_down tried here (straight down and each joint
  // limit's edge) tips a finger under the guard, but at about -38 deg the fingers clear it,
  // and top_down used to refuse the target as below the floor.
  const Eigen::Vector3d p = mm(315.507234, -179.333710, 18.278557);
  ReachQuery query = at(p);
  ASSERT_TRUE(testing::find_clear_of_floor(braccio(), coarse_oracle(), query, 2.0));
  IkRequest request;
  request.p_WG = p;
  const IkResult ik = solve_ik(braccio(), request);
  ASSERT_TRUE(ik) << ik.error().message;
  EXPECT_TRUE(testing::clear_of_floor(braccio(), ik->q));
  EXPECT_LT((gripper_centre_pose(braccio(), ik->q).translation() - p).norm(), 1e-9);
}

TEST(IkNoSolutionOracle, AgreesWithTheIkNearTheWorkspaceSurfaces) {
  int solved = 0, refused = 0;
  for (const Eigen::Vector3d& p : testing::points_near_workspace_surfaces(60, 13, 0.010)) {
    (expect_agreement(oracle(), p) ? solved : refused) += 1;
  }
  EXPECT_GT(solved, 10);
  EXPECT_GT(refused, 5);
}

TEST(IkNoSolutionOracle, AgreesWithTheIkEitherSideOfTheEdgesOfReach) {
  const auto points = testing::points_across_reach_edges(braccio(), 12, 17, {1e-5, 3e-4, 3e-3});
  int solved = 0, refused = 0;
  for (const Eigen::Vector3d& p : points) (expect_agreement(oracle(), p) ? solved : refused) += 1;
  EXPECT_GT(solved, 20);
  EXPECT_GT(refused, 20);
}

TEST(IkNoSolutionOracle, AgreesWithTheIkEitherSideOfTheEndsOfItsApproachArcs) {
  const auto cases = testing::approaches_across_arc_ends(
      6, 19, {deg_to_rad(0.001), deg_to_rad(0.05), deg_to_rad(0.5)});
  int solved = 0, refused = 0;
  for (const auto& [p, phi] : cases) (expect_agreement(oracle(), p, phi) ? solved : refused) += 1;
  EXPECT_GT(solved, 10);
  EXPECT_GT(refused, 10);
}

}  // namespace
}  // namespace braccio::model
