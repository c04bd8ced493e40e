#pragma once
// The firmware's own checks of a setpoint, independent of the gateway's (which enforces the
// same limits first): the Braccio library's joint limits, each servo's rated speed between
// consecutive setpoints, and the floor guard (forward kinematics in float over the guarded
// shapes of the URDF). A setpoint that fails one is refused, never played.

#include <stdint.h>

#include "braccio_fw/arm.h"
#include "braccio_fw/commands.h"

namespace braccio {
namespace fw {

/// What a refusal reports (setpoint_refused's reason, channel, value and limit).
struct Refusal {
  uint8_t reason = 0;
  uint8_t channel = 0;  // 1..6 for M1..M6, 0 for the floor guard
  int32_t value = 0;
  int32_t limit = 0;
};

/// True if every angle is inside its servo range; else fills `refusal` for the first one out.
bool within_joint_limits(const int16_t* cdeg, Refusal* refusal);

/// True if no servo moves faster than its rated speed going from `from` (held or played at
/// from_frame) to `to` at to_frame (later than from_frame).
bool within_speed_limits(const int16_t* from, uint32_t from_frame, const int16_t* to,
                         uint32_t to_frame, Refusal* refusal);

/// The lowest point of the arm for servo angles in cdeg, on an arm whose servo zeros sit
/// offset_cdeg from the URDF's (calibration.h): the lowest guarded shape or the gripper
/// centre, in metres above the table's z = 0, and which link of the generated chain.
struct FloorClearance {
  float lowest_z_m = 0.0f;
  uint8_t link = 0;
};
FloorClearance floor_clearance(const int16_t* cdeg, const int16_t* offset_cdeg);

/// True if the arm stays at or above table_z + margin everywhere.
bool above_floor(const int16_t* cdeg, const int16_t* offset_cdeg, Refusal* refusal);

}  // namespace fw
}  // namespace braccio
