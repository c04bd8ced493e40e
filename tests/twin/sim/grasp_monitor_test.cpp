#include "braccio/sim/grasp_monitor.hpp"

#include <gtest/gtest.h>

namespace braccio::sim {
namespace {

struct Step {
  bool left = false, right = false, table = false, opening = false;
  Eigen::Vector3d p_GO = Eigen::Vector3d::Zero();  // object in the gripper frame
};

GraspState feed(GraspMonitor& m, const Step& s) {
  GraspMonitor::Input in;
  in.contacts.left_finger = s.left;
  in.contacts.right_finger = s.right;
  in.contacts.table = s.table;
  in.X_WG = Eigen::Translation3d(0.1, 0.2, 0.3) * Eigen::AngleAxisd(0.5, Eigen::Vector3d::UnitZ());
  in.X_WO = in.X_WG * Eigen::Translation3d(s.p_GO);
  in.gripper_opening = s.opening;
  return m.update(in);
}

TEST(GraspMonitor, PickLiftAndRelease) {
  GraspMonitor m;
  EXPECT_EQ(feed(m, {.table = true}), GraspState::kFree);
  EXPECT_EQ(feed(m, {.left = true, .table = true}), GraspState::kTouched);
  EXPECT_EQ(feed(m, {.left = true, .right = true, .table = true}), GraspState::kTouched);
  EXPECT_EQ(feed(m, {.left = true, .right = true}), GraspState::kHeld);
  EXPECT_DOUBLE_EQ(m.slip_m(), 0.0);
  // 0.05 mm per frame is 2.5 mm/s: still held, the slip accumulates.
  EXPECT_EQ(feed(m, {.left = true, .right = true, .p_GO = {0, 0, 0.00005}}), GraspState::kHeld);
  EXPECT_NEAR(m.slip_m(), 0.00005, 1e-12);
  EXPECT_EQ(feed(m, {.left = true, .right = true, .table = true}), GraspState::kTouched);
  EXPECT_EQ(feed(m, {.table = true, .opening = true}), GraspState::kFree);
}

// The threshold itself, from both sides: 5 mm/s relative to the hand (0.1 mm in a 20 ms frame).
TEST(GraspMonitor, SlipStartsJustAboveFiveMillimetresASecond) {
  GraspMonitor m;
  feed(m, {.left = true, .right = true});
  // 0.09 mm in a frame (4.5 mm/s): held.
  EXPECT_EQ(feed(m, {.left = true, .right = true, .p_GO = {0, 0, 0.00009}}), GraspState::kHeld);
  // 0.12 mm more in the next (6 mm/s): slipping.
  EXPECT_EQ(feed(m, {.left = true, .right = true, .p_GO = {0, 0, 0.00021}}), GraspState::kSlipping);
}

TEST(GraspMonitor, SlippingThenDropped) {
  GraspMonitor m;
  feed(m, {.left = true, .right = true});
  // 1 mm in a frame is 50 mm/s relative to the hand.
  EXPECT_EQ(feed(m, {.left = true, .right = true, .p_GO = {0, 0, -0.001}}), GraspState::kSlipping);
  EXPECT_NEAR(m.slip_m(), 0.001, 1e-12);
  EXPECT_EQ(feed(m, {.left = true, .p_GO = {0, 0, -0.001}}), GraspState::kSlipping);
  EXPECT_EQ(feed(m, {.p_GO = {0, 0, -0.01}}), GraspState::kDropped);
  EXPECT_EQ(feed(m, {.table = true}), GraspState::kDropped);  // sticky on the table
  // A pad resting on it is no new grasp; both pads closing on it again are.
  EXPECT_EQ(feed(m, {.left = true, .table = true}), GraspState::kDropped);
  EXPECT_EQ(feed(m, {.left = true, .right = true, .table = true}), GraspState::kTouched);
}

// A ball that slides out along one pad reaches the table with that pad still on it: dropped,
// and it stays dropped while the pad rests on it. (It used to be reported merely touched, so a
// job never learnt of the drop.)
TEST(GraspMonitor, SlidOutAlongOnePadToTheTableIsDropped) {
  GraspMonitor m;
  feed(m, {.left = true, .right = true});
  EXPECT_EQ(feed(m, {.left = true, .p_GO = {0, 0, -0.004}}), GraspState::kSlipping);
  EXPECT_EQ(feed(m, {.left = true, .p_GO = {0, 0, -0.012}}), GraspState::kSlipping);
  EXPECT_EQ(feed(m, {.left = true, .table = true, .p_GO = {0, 0, -0.03}}), GraspState::kDropped);
  EXPECT_EQ(feed(m, {.left = true, .table = true, .p_GO = {0, 0, -0.03}}), GraspState::kDropped);
}

// Set down on the table, a held ball whose contacts flicker to one pad is placed, not dropped:
// it has not moved in the hand. Opening on the table is a release.
TEST(GraspMonitor, APlacementWithAFlickeringPadIsNotADrop) {
  GraspMonitor m;
  feed(m, {.left = true, .right = true});
  EXPECT_EQ(feed(m, {.right = true, .table = true, .p_GO = {0, 0, 0.0005}}), GraspState::kTouched);
  GraspMonitor released;
  feed(released, {.left = true, .right = true});
  EXPECT_EQ(feed(released, {.left = true, .table = true, .opening = true, .p_GO = {0, 0, -0.03}}),
            GraspState::kTouched);
}

TEST(GraspMonitor, ReleasedWhenTheGripperOpensInTheAir) {
  GraspMonitor m;
  feed(m, {.left = true, .right = true});
  EXPECT_EQ(feed(m, {.opening = true}), GraspState::kFree);
}

}  // namespace
}  // namespace braccio::sim
