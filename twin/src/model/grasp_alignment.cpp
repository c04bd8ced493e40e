#include "braccio/model/grasp_alignment.hpp"

#include <cmath>

#include "braccio/model/forward_kinematics.hpp"
#include "braccio/model/units.hpp"

namespace braccio::model {
namespace {

// Into (-pi/4, pi/4]: a box looks the same every quarter turn.
double wrap_quarter(double a) {
  const double q = kPi / 2.0;
  return a - q * std::round(a / q);
}

}  // namespace

double wrist_roll_to_align(const ArmModel& model, const JointPositions& q, double object_yaw) {
  const auto closing_axis_yaw = [&](double roll) {
    JointPositions at = q;
    at[kWristRoll] = roll;
    const Eigen::Vector3d y = gripper_centre_pose(model, at).rotation().col(1);
    return std::atan2(y.y(), y.x());
  };
  const double a0 = closing_axis_yaw(0.0);
  // Which way a positive roll turns the axis, seen from above, depends on the hand's pose.
  const double sign = wrap_quarter(closing_axis_yaw(0.1) - a0) > 0.0 ? 1.0 : -1.0;
  return sign * wrap_quarter(object_yaw - a0);
}

}  // namespace braccio::model
