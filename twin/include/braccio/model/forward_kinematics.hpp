#pragma once
// Forward kinematics along the URDF chain. Poses are of link frames in the world frame (the
// root link's frame: table top at z = 0), in metres.

#include <vector>

#include "braccio/model/arm_model.hpp"

namespace braccio::model {

/// Position of every joint of the model (actuated ones from q, mimic joints from their
/// master, fixed ones 0), indexed like model.joints().
std::vector<double> all_joint_positions(const ArmModel& model, const JointPositions& q);

/// X_WL of every link, indexed like model.links(). The overload with an output vector does not
/// allocate once the vector has the right size.
void forward_kinematics(const ArmModel& model, const JointPositions& q,
                        std::vector<Eigen::Isometry3d>& X_WL);
std::vector<Eigen::Isometry3d> forward_kinematics(const ArmModel& model, const JointPositions& q);

/// X_WG: the gripper centre frame (z along the hand, pointing away from the wrist).
Eigen::Isometry3d gripper_centre_pose(const ArmModel& model, const JointPositions& q);

}  // namespace braccio::model
