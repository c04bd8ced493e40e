// ik_no_solution_oracle_test.cpp on many more targets, with a denser oracle: random targets
// over the whole reach, near the workspace's surfaces, either side of the edges of reach and
// of the approach arcs, and above the floor. Slow (a few minutes): labelled "slow".

#include <gtest/gtest.h>

#include <random>

#include "braccio/model/inverse_kinematics.hpp"
#include "fk_reach_oracle.hpp"
#include "ik_oracle_checks.hpp"
#include "test_model.hpp"

namespace braccio::model {
namespace {

using testing::braccio;
using testing::expect_agreement;
using testing::FkReachOracle;

const FkReachOracle& dense_oracle() {
  static const FkReachOracle instance(braccio(), 9, 4);
  return instance;
}

void expect_mixed(int solved, int refused, int at_least) {
  EXPECT_GE(solved, at_least);
  EXPECT_GE(refused, at_least);
}

TEST(IkNoSolutionOracleSweep, AgreesWithTheIkOnRandomTargetsAroundTheArm) {
  std::mt19937_64 rng(23);
  std::uniform_real_distribution<double> xy(-0.45, 0.45), z(-0.05, 0.52);
  int solved = 0, refused = 0;
  for (int i = 0; i < 2000; ++i) {
    (expect_agreement(dense_oracle(), Eigen::Vector3d(xy(rng), xy(rng), z(rng))) ? solved
                                                                                 : refused) += 1;
  }
  expect_mixed(solved, refused, 200);
}

TEST(IkNoSolutionOracleSweep, AgreesWithTheIkNearTheWorkspaceSurfaces) {
  int solved = 0, refused = 0;
  for (const Eigen::Vector3d& p : testing::points_near_workspace_surfaces(2000, 29, 0.010)) {
    (expect_agreement(dense_oracle(), p) ? solved : refused) += 1;
  }
  expect_mixed(solved, refused, 200);
}

TEST(IkNoSolutionOracleSweep, AgreesWithTheIkEitherSideOfTheEdgesOfReach) {
  int solved = 0, refused = 0;
  for (const Eigen::Vector3d& p :
       testing::points_across_reach_edges(braccio(), 200, 31, {1e-5, 3e-4, 3e-3})) {
    (expect_agreement(dense_oracle(), p) ? solved : refused) += 1;
  }
  expect_mixed(solved, refused, 300);
}

TEST(IkNoSolutionOracleSweep, AgreesWithTheIkEitherSideOfTheEndsOfItsApproachArcs) {
  int solved = 0, refused = 0;
  for (const auto& [p, phi] : testing::approaches_across_arc_ends(
           150, 37, {deg_to_rad(0.001), deg_to_rad(0.05), deg_to_rad(0.5)})) {
    (expect_agreement(dense_oracle(), p, phi) ? solved : refused) += 1;
  }
  expect_mixed(solved, refused, 300);
}

TEST(IkNoSolutionOracleSweep, FindsAPoseClearOfTheFloorExactlyWhereTheIkDoes) {
  const FkReachOracle oracle(braccio(), 6, 2);
  std::mt19937_64 rng(41);
  std::uniform_real_distribution<double> xy(-0.42, 0.42), z(0.003, 0.03);
  int below = 0, solved = 0;
  for (int i = 0; i < 60; ++i) {
    const Eigen::Vector3d p(xy(rng), xy(rng), z(rng));
    IkRequest request;
    request.p_WG = p;
    const IkResult ik = solve_ik(braccio(), request);
    if (!ik && ik.error().reason != IkFailureReason::kBelowFloor) continue;  // not the floor's
    testing::ReachQuery query;
    query.p_WG = p;
    const bool clear = testing::find_clear_of_floor(braccio(), oracle, query, 1.0).has_value();
    EXPECT_EQ(clear, ik.has_value())
        << testing::describe(p, std::nullopt) << ": " << (ik ? "solved" : ik.error().message);
    (ik ? solved : below) += 1;
  }
  expect_mixed(solved, below, 10);
}

}  // namespace
}  // namespace braccio::model
