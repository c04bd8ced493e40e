#pragma once
// GraspMonitor: one object's grasp state, updated once per servo frame from its contacts, its
// pose and the gripper centre's pose (all from the physics). Pure logic, no Bullet.
//
//   free --arm contact--> touched --both pads, off the table--> held <--> slipping
//   held/slipping --no pad, gripper not opening--> dropped (until both pads touch it again)
//   held/slipping --one pad, on the table, kFallenM from where it was gripped, gripper not
//                   opening--> dropped (it slid out along the pad)
//   held/slipping --no pad, gripper opening--> free (released)
//
// Slipping: the object moves relative to the gripper faster than kSlipSpeed, or only one pad
// still touches it while it is off the table. A held object set down on the table with both
// pads is touched (placed), not dropped.

#include <Eigen/Geometry>

#include "braccio/sim/twin_state.hpp"

namespace braccio::sim {

class GraspMonitor {
 public:
  static constexpr double kSlipSpeed = 0.005;  // m/s relative to the gripper: 0.1 mm per frame
  // How far from its grip point (in the gripper frame) a held object that reaches the table with
  // one pad has fallen: a placement's contacts may flicker to one pad, but it moves no 10 mm.
  static constexpr double kFallenM = 0.01;

  struct Input {
    ContactSummary contacts;
    Eigen::Isometry3d X_WO = Eigen::Isometry3d::Identity();
    Eigen::Isometry3d X_WG = Eigen::Isometry3d::Identity();
    bool gripper_opening = false;  // the gripper's command is wider than the measured opening
    double frame_s = 0.02;         // time since the previous update
  };

  GraspState update(const Input& in);
  GraspState state() const { return state_; }
  /// Displacement in the gripper frame since the object became held (m); 0 if not held.
  double slip_m() const { return slip_m_; }

 private:
  GraspState state_ = GraspState::kFree;
  Eigen::Vector3d p_GO_at_grasp_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d p_GO_previous_ = Eigen::Vector3d::Zero();
  bool have_previous_ = false;
  double slip_m_ = 0.0;
};

}  // namespace braccio::sim
