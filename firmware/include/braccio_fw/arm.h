#pragma once
// The arm's numbers as the firmware uses them, from the header generated out of
// assets/braccio.urdf at build time (braccio_arm_constants.h), plus the timing of the servo
// frame, which the firmware's timers own.

#include <stdint.h>

#include "braccio_arm_constants.h"

namespace braccio {
namespace fw {

constexpr uint8_t kServoCount = BRACCIO_SERVO_COUNT;
static_assert(kServoCount == 6, "the command table carries six servo angles (M1..M6)");

/// One servo frame: a setpoint is played and the pulses repeat every 20 ms (50 Hz).
constexpr uint32_t kFramePeriodUs = 20000;
/// The link watchdog: no valid block for this long holds the arm.
constexpr uint32_t kWatchdogMs = 500;
constexpr uint32_t kWatchdogFrames = kWatchdogMs * 1000 / kFramePeriodUs;

constexpr uint8_t kServoPin[kServoCount] = BRACCIO_SERVO_PINS;
constexpr int16_t kServoLowCdeg[kServoCount] = BRACCIO_SERVO_LOW_CDEG;
constexpr int16_t kServoHighCdeg[kServoCount] = BRACCIO_SERVO_HIGH_CDEG;
constexpr int16_t kServoHomeCdeg[kServoCount] = BRACCIO_SERVO_HOME_CDEG;
constexpr float kServoMaxSpeedDegS[kServoCount] = BRACCIO_SERVO_MAX_SPEED_DEG_S;
constexpr float kServoZeroDeg[kServoCount] = BRACCIO_SERVO_ZERO_DEG;
constexpr float kServoSign[kServoCount] = BRACCIO_SERVO_SIGN;
constexpr float kServoUnitPerDeg[kServoCount] = BRACCIO_SERVO_UNIT_PER_DEG;

/// The most a servo may move in one frame at its rated speed, in centidegrees. One
/// centidegree more is allowed because the host rounds each angle to a centidegree.
constexpr int32_t max_step_cdeg(uint8_t servo) {
  return static_cast<int32_t>(kServoMaxSpeedDegS[servo] * 100.0f *
                                  (static_cast<float>(kFramePeriodUs) / 1e6f) +
                              0.5f) +
         1;
}

}  // namespace fw
}  // namespace braccio
