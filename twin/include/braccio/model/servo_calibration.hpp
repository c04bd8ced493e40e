#pragma once
// Servo degrees M1..M6 <-> joint positions, through each joint's <braccio:servo> calibration.

#include <optional>
#include <string>

#include "braccio/common/expected.hpp"
#include "braccio/model/arm_model.hpp"

namespace braccio::model {

/// Joint positions for servo degrees; refuses a non-finite value or one outside the joint's
/// range, naming the channel and the allowed servo degrees ("M2 = 170 deg is outside 15..165").
Expected<JointPositions, std::string> servo_to_joints(const ArmModel& model,
                                                      const ServoDegrees& servo);

/// Servo degrees for joint positions (no range check: see check_joint_limits).
ServoDegrees joints_to_servo(const ArmModel& model, const JointPositions& q);

/// The servo-degree range of one actuated joint, low to high.
struct ServoRange {
  double low_deg = 0.0;
  double high_deg = 0.0;
};
ServoRange servo_range(const ArmModel& model, int joint_index);

/// Why q is not a pose the arm can take (non-finite, or outside a joint's limits, named in
/// servo degrees and joint units); empty if it is.
std::optional<std::string> check_joint_limits(const ArmModel& model, const JointPositions& q);

}  // namespace braccio::model
