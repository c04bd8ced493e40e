// FK(IK(p)) = p over 100 000 random points of the workspace, and for every point the closed
// form refuses, a dense search over the approach angle that finds no solution either.
// Slow (about a minute): labelled "slow".

#include <gtest/gtest.h>

#include <cstdio>
#include <random>

#include "braccio/model/forward_kinematics.hpp"
#include "braccio/model/servo_calibration.hpp"
#include "braccio/model/workspace.hpp"
#include "ik_test_support.hpp"
#include "test_model.hpp"

namespace braccio::model {
namespace {

using testing::braccio;

std::vector<Eigen::Vector3d> random_workspace_points(int count, uint64_t seed) {
  std::mt19937_64 rng(seed);
  const Workspace& ws = braccio().workspace();
  std::uniform_real_distribution<double> xy(-ws.radius, ws.radius), z(0.0, ws.radius);
  std::vector<Eigen::Vector3d> points;
  while (static_cast<int>(points.size()) < count) {
    const Eigen::Vector3d p(xy(rng), xy(rng), z(rng));
    if (inside_workspace(ws, p)) points.push_back(p);
  }
  return points;
}

TEST(IkWorkspaceSweep, TopDownOn100000RandomPointsFailsOnlyWhereNoSolutionExists) {
  const std::vector<Eigen::Vector3d> points = random_workspace_points(100000, 42);
  int solved = 0, refused = 0, lab_report_solved = 0;
  double worst_mm = 0.0;
  std::vector<Eigen::Vector3d> refused_points;
  for (const Eigen::Vector3d& p : points) {
    IkRequest request;
    request.p_WG = p;
    request.check_floor = false;  // kinematics only: many random points lie on the table
    const IkResult result = solve_ik(braccio(), request);
    request.strategy = IkStrategy::kLabReportSweep;
    const IkResult swept = solve_ik(braccio(), request);
    if (swept) {
      ++lab_report_solved;
      ASSERT_TRUE(result) << "the lab report's sweep solves (" << p.transpose() * 1e3
                          << ") mm but top_down refuses it";
      worst_mm = std::max(
          worst_mm, (gripper_centre_pose(braccio(), swept->q).translation() - p).norm() * 1e3);
    }
    if (result) {
      ++solved;
      worst_mm = std::max(
          worst_mm, (gripper_centre_pose(braccio(), result->q).translation() - p).norm() * 1e3);
      ASSERT_FALSE(check_joint_limits(braccio(), result->q));
    } else {
      ++refused;
      ASSERT_TRUE(result.error().reason == IkFailureReason::kJointLimit ||
                  result.error().reason == IkFailureReason::kBeyondReach)
          << result.error().message;
      refused_points.push_back(p);
    }
  }
  // The lab report's whole-degree sweep misses the points whose feasible approach angles lie
  // between two whole degrees.
  std::printf(
      "top_down: %d solved, %d refused; lab_report_sweep: %d solved; worst |FK(IK(p)) - p| = "
      "%.3g mm\n",
      solved, refused, lab_report_solved, worst_mm);
  EXPECT_LT(worst_mm, 1e-6);
  // Every refusal: no approach angle on a 0.05-degree grid has a solution either.
  for (const Eigen::Vector3d& p : refused_points) {
    EXPECT_FALSE(testing::dense_best_distance_from_down(braccio(), p, 0.05))
        << "closed form refused (" << p.transpose() * 1e3 << ") mm but a dense search solves it";
  }
}

TEST(IkWorkspaceSweep, TopDownIsAsCloseToDownAsADenseSearch) {
  for (const Eigen::Vector3d& p : random_workspace_points(300, 7)) {
    IkRequest request;
    request.p_WG = p;
    request.check_floor = false;
    const IkResult result = solve_ik(braccio(), request);
    const auto dense = testing::dense_best_distance_from_down(braccio(), p, 0.02);
    ASSERT_EQ(result.has_value(), dense.has_value()) << (p.transpose() * 1e3);
    if (!result) continue;
    const double from_down = std::abs(std::remainder(result->approach_angle + kPi / 2, 2 * kPi));
    EXPECT_LE(from_down, *dense + 1e-9) << (p.transpose() * 1e3);
  }
}

TEST(IkWorkspaceSweep, LabReportSweepEqualsTheLiteralSweepDegreeByDegree) {
  int solved = 0;
  for (const Eigen::Vector3d& p : random_workspace_points(3000, 11)) {
    IkRequest request;
    request.p_WG = p;
    request.strategy = IkStrategy::kLabReportSweep;
    request.check_floor = false;
    const IkResult fast = solve_ik(braccio(), request);
    const auto literal = testing::literal_lab_report_sweep(braccio(), p);
    ASSERT_EQ(fast.has_value(), literal.has_value()) << (p.transpose() * 1e3);
    if (!fast) continue;
    ++solved;
    EXPECT_EQ(fast->approach_angle, literal->approach_angle) << (p.transpose() * 1e3);
    EXPECT_EQ(fast->branch, literal->branch);
    EXPECT_TRUE(fast->q.isApprox(literal->q, 1e-14));
    EXPECT_LT((gripper_centre_pose(braccio(), fast->q).translation() - p).norm(), 1e-9);
  }
  EXPECT_GT(solved, 2500);
}

}  // namespace
}  // namespace braccio::model
