#pragma once
// Aligning the fingers with a box.

#include "braccio/model/arm_model.hpp"

namespace braccio::model {

/// The wrist roll (rad) that turns the fingers' closing axis (the gripper frame's y) onto the
/// faces of a box yawed by `object_yaw` (rad, about the world z), with the arm at pose q (its
/// own wrist roll ignored). A box looks the same every quarter turn, so this is the smallest
/// such roll, within +-45 degrees.
double wrist_roll_to_align(const ArmModel& model, const JointPositions& q, double object_yaw);

}  // namespace braccio::model
