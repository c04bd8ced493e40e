#include "braccio/model/forward_kinematics.hpp"

namespace braccio::model {
namespace {

Eigen::Isometry3d joint_motion(const Joint& joint, double position) {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  switch (joint.type) {
    case JointType::kRevolute:
      X.linear() = Eigen::AngleAxisd(position, joint.axis).toRotationMatrix();
      break;
    case JointType::kPrismatic:
      X.translation() = position * joint.axis;
      break;
    case JointType::kFixed:
      break;
  }
  return X;
}

double joint_position(const ArmModel& model, const Joint& joint, const JointPositions& q) {
  if (joint.actuated_index >= 0) return q[joint.actuated_index];
  if (joint.mimic_of >= 0) {
    const Joint& master = model.joints()[static_cast<size_t>(joint.mimic_of)];
    return joint.mimic_multiplier * joint_position(model, master, q) + joint.mimic_offset;
  }
  return 0.0;
}

}  // namespace

std::vector<double> all_joint_positions(const ArmModel& model, const JointPositions& q) {
  std::vector<double> positions;
  positions.reserve(model.joints().size());
  for (const Joint& joint : model.joints()) positions.push_back(joint_position(model, joint, q));
  return positions;
}

void forward_kinematics(const ArmModel& model, const JointPositions& q,
                        std::vector<Eigen::Isometry3d>& X_WL) {
  X_WL.resize(model.links().size());
  X_WL[static_cast<size_t>(model.root_link())] = Eigen::Isometry3d::Identity();
  for (const Joint& joint : model.joints()) {  // topological order: the parent is already placed
    X_WL[static_cast<size_t>(joint.child_link)] =
        X_WL[static_cast<size_t>(joint.parent_link)] * joint.X_PJ *
        joint_motion(joint, joint_position(model, joint, q));
  }
}

std::vector<Eigen::Isometry3d> forward_kinematics(const ArmModel& model, const JointPositions& q) {
  std::vector<Eigen::Isometry3d> X_WL;
  forward_kinematics(model, q, X_WL);
  return X_WL;
}

Eigen::Isometry3d gripper_centre_pose(const ArmModel& model, const JointPositions& q) {
  // Walk up from the gripper centre to the root, then compose downwards.
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  for (int link = model.gripper_centre_link(); link != model.root_link();) {
    const Joint& joint =
        model.joints()[static_cast<size_t>(model.links()[static_cast<size_t>(link)].parent_joint)];
    X = joint.X_PJ * joint_motion(joint, joint_position(model, joint, q)) * X;
    link = joint.parent_link;
  }
  return X;
}

}  // namespace braccio::model
