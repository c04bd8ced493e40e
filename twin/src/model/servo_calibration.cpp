#include "braccio/model/servo_calibration.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace braccio::model {
namespace {

std::string format_deg(double value) {
  char text[32];
  std::snprintf(text, sizeof text, "%.6g", value);
  return text;
}

}  // namespace

ServoRange servo_range(const ArmModel& model, int joint_index) {
  const Joint& joint = model.actuated_joint(joint_index);
  const double a = joint.servo->to_servo(joint.lower);
  const double b = joint.servo->to_servo(joint.upper);
  return {std::min(a, b), std::max(a, b)};
}

Expected<JointPositions, std::string> servo_to_joints(const ArmModel& model,
                                                      const ServoDegrees& servo) {
  JointPositions q;
  for (int i = 0; i < kJointCount; ++i) {
    const double value = servo[static_cast<size_t>(i)];
    const Joint& joint = model.actuated_joint(i);
    if (!std::isfinite(value)) {
      return unexpected("M" + std::to_string(i + 1) + " (" + joint.name + ") is " +
                        format_deg(value) + "; servo angles must be finite numbers of degrees");
    }
    const ServoRange range = servo_range(model, i);
    // Half a micro-degree of slack so that a limit converted to servo degrees and back passes.
    constexpr double kSlackDeg = 5e-7;
    if (value < range.low_deg - kSlackDeg || value > range.high_deg + kSlackDeg) {
      return unexpected("M" + std::to_string(i + 1) + " (" + joint.name +
                        ") = " + format_deg(value) + " deg is outside " +
                        format_deg(range.low_deg) + ".." + format_deg(range.high_deg) + " deg");
    }
    q[i] = std::clamp(joint.servo->to_joint(value), joint.lower, joint.upper);
  }
  return q;
}

ServoDegrees joints_to_servo(const ArmModel& model, const JointPositions& q) {
  ServoDegrees servo{};
  for (int i = 0; i < kJointCount; ++i) {
    servo[static_cast<size_t>(i)] = model.actuated_joint(i).servo->to_servo(q[i]);
  }
  return servo;
}

std::optional<std::string> check_joint_limits(const ArmModel& model, const JointPositions& q) {
  for (int i = 0; i < kJointCount; ++i) {
    const Joint& joint = model.actuated_joint(i);
    if (!std::isfinite(q[i])) {
      return "joint " + joint.name + " (M" + std::to_string(i + 1) + ") is not a finite number";
    }
    constexpr double kSlack = 1e-9;
    if (q[i] < joint.lower - kSlack || q[i] > joint.upper + kSlack) {
      const ServoRange range = servo_range(model, i);
      return "joint " + joint.name + " (M" + std::to_string(i + 1) + ") at servo " +
             format_deg(joint.servo->to_servo(q[i])) + " deg is outside " +
             format_deg(range.low_deg) + ".." + format_deg(range.high_deg) + " deg";
    }
  }
  return std::nullopt;
}

}  // namespace braccio::model
