#pragma once
// Servo angle to pulse width, as the Arduino Servo library maps it (write(deg): 0..180 deg
// to MIN_PULSE_WIDTH..MAX_PULSE_WIDTH, 544..2400 us), at the firmware's 0.5 us timer tick.
// These two numbers are the Servo library's, not the arm's: the Braccio's servos were
// calibrated against them, so the URDF's servo degrees mean these widths.

#include <stdint.h>

namespace braccio {
namespace fw {

constexpr uint16_t kPulseMinUs = 544;   // Servo.h MIN_PULSE_WIDTH: 0 degrees
constexpr uint16_t kPulseMaxUs = 2400;  // Servo.h MAX_PULSE_WIDTH: 180 degrees
constexpr uint8_t kPulseTicksPerUs = 2;

/// Width in 0.5 us ticks for an angle in centidegrees (0..18000), rounded to the nearest tick.
constexpr uint16_t pulse_ticks(int16_t cdeg) {
  return static_cast<uint16_t>(
      (static_cast<int32_t>(kPulseMinUs) * kPulseTicksPerUs * 18000 +
       static_cast<int32_t>(cdeg) * (kPulseMaxUs - kPulseMinUs) * kPulseTicksPerUs + 9000) /
      18000);
}
static_assert(pulse_ticks(0) == 1088 && pulse_ticks(18000) == 4800 && pulse_ticks(9000) == 2944,
              "544 us, 2400 us and their middle");

}  // namespace fw
}  // namespace braccio
