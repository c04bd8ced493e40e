#pragma once
// The lab report's "logical" joint degrees (its IK's output, chapter 4.4.2, and the input of its DH
// table): base, shoulder, elbow, wrist pitch. DH angle = logical + the table's theta offset
// (-90, 0, -90, -90 degrees). In logical degrees 90 on every joint is the arm straight up, and
// AD's write block turns them into servo degrees as 180 - b, 177 - s, 180 - e, 180 - w (177
// is that arm's shoulder calibration; this project's calibration lives in the URDF).

#include <array>

#include "braccio/model/arm_model.hpp"

namespace braccio::model {

using LabReportDegrees = std::array<double, 4>;

LabReportDegrees to_lab_report_degrees(const ArmModel& model, const JointPositions& q);
/// Joint positions for the lab report's logical degrees; wrist roll and gripper at 0.
JointPositions from_lab_report_degrees(const ArmModel& model, const LabReportDegrees& logical);

}  // namespace braccio::model
