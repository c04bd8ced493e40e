#include "braccio/sim/grasp_monitor.hpp"

namespace braccio::sim {

GraspState GraspMonitor::update(const Input& in) {
  const ContactSummary& c = in.contacts;
  const Eigen::Vector3d p_GO = in.X_WG.inverse() * in.X_WO.translation();
  const double rel_speed = have_previous_ ? (p_GO - p_GO_previous_).norm() / in.frame_s : 0.0;
  p_GO_previous_ = p_GO;
  have_previous_ = true;

  const bool was_held = state_ == GraspState::kHeld || state_ == GraspState::kSlipping;
  const bool any_pad = c.left_finger || c.right_finger;
  const bool both_pads = c.left_finger && c.right_finger;
  const bool any_arm = any_pad || c.other_arm_link;
  const bool fell_from_grasp = was_held && (p_GO - p_GO_at_grasp_).norm() > kFallenM;

  if (was_held && !c.table && !any_pad) {
    state_ = in.gripper_opening ? GraspState::kFree : GraspState::kDropped;
  } else if (was_held && !c.table && !both_pads) {
    state_ = GraspState::kSlipping;  // one pad left: on its way out
  } else if (was_held && c.table && !both_pads && !in.gripper_opening && fell_from_grasp) {
    state_ = GraspState::kDropped;  // it slid out along one pad down to the table
  } else if (both_pads && !c.table) {
    if (!was_held) p_GO_at_grasp_ = p_GO;
    state_ = rel_speed > kSlipSpeed ? GraspState::kSlipping : GraspState::kHeld;
  } else if (state_ == GraspState::kDropped && !both_pads) {
    // Still dropped: a pad or a link resting on it is no new grasp.
  } else if (any_arm) {
    state_ = GraspState::kTouched;
  } else if (state_ != GraspState::kDropped) {
    state_ = GraspState::kFree;
  }
  const bool held = state_ == GraspState::kHeld || state_ == GraspState::kSlipping;
  slip_m_ = held ? (p_GO - p_GO_at_grasp_).norm() : 0.0;
  return state_;
}

}  // namespace braccio::sim
