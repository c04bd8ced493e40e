#include "braccio/model/lab_report_convention.hpp"

#include "braccio/model/units.hpp"

namespace braccio::model {

// q1 = sb theta1, q2 = s2 (90 - theta2), q3 = -s3 theta3, q4 = -s4 theta4 (degrees), with
// theta = logical + offset and the axis signs s of the URDF.
LabReportDegrees to_lab_report_degrees(const ArmModel& model, const JointPositions& q) {
  const PlanarChain& c = model.planar_chain();
  return {rad_to_deg(c.base_axis_sign * q[kBase]) + 90.0,
          90.0 - rad_to_deg(c.pitch_axis_sign[0] * q[kShoulder]),
          -rad_to_deg(c.pitch_axis_sign[1] * q[kElbow]) + 90.0,
          -rad_to_deg(c.pitch_axis_sign[2] * q[kWristPitch]) + 90.0};
}

JointPositions from_lab_report_degrees(const ArmModel& model, const LabReportDegrees& logical) {
  const PlanarChain& c = model.planar_chain();
  JointPositions q = JointPositions::Zero();
  q[kBase] = c.base_axis_sign * deg_to_rad(logical[0] - 90.0);
  q[kShoulder] = c.pitch_axis_sign[0] * deg_to_rad(90.0 - logical[1]);
  q[kElbow] = -c.pitch_axis_sign[1] * deg_to_rad(logical[2] - 90.0);
  q[kWristPitch] = -c.pitch_axis_sign[2] * deg_to_rad(logical[3] - 90.0);
  return q;
}

}  // namespace braccio::model
