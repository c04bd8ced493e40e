#pragma once
// The Arduino Mega 2560 and the Braccio shield as the firmware drives them: 16 MHz, servo
// pins on the timers' compare outputs where a 16-bit timer owns the pin, pin 12 switching the
// servos' power (the shield's soft start). Pin to port mapping: ArduinoCore-avr's
// variants/mega/pins_arduino.h.

#include <avr/io.h>
#include <stdint.h>

#include "braccio_fw/arm.h"

namespace braccio {
namespace fw {

/// Timer ticks: prescaler 8 at 16 MHz is 0.5 us, 40000 ticks one 20 ms frame.
constexpr uint16_t kTicksPerUs = 2;
constexpr uint16_t kFrameTicks = static_cast<uint16_t>(kFramePeriodUs * kTicksPerUs);
static_assert(F_CPU == 16000000UL, "the timers' 0.5 us tick assumes 16 MHz");

/// How each servo pin is pulsed.
enum class PulseOutput : uint8_t {
  kOc1a,     // pin 11, PB5: Timer1 compare A
  kSoftPb4,  // pin 10, PB4: Timer2's pin (8-bit, too coarse): edges timed in software
  kSoftPh6,  // pin 9, PH6: the same
  kOc4a,     // pin 6, PH3: Timer4 compare A
  kOc3a,     // pin 5, PE3: Timer3 compare A
  kOc3c,     // pin 3, PE5: Timer3 compare C
  kNone,
};

constexpr PulseOutput output_of_pin(uint8_t pin) {
  return pin == 11   ? PulseOutput::kOc1a
         : pin == 10 ? PulseOutput::kSoftPb4
         : pin == 9  ? PulseOutput::kSoftPh6
         : pin == 6  ? PulseOutput::kOc4a
         : pin == 5  ? PulseOutput::kOc3a
         : pin == 3  ? PulseOutput::kOc3c
                     : PulseOutput::kNone;
}

/// The servo channel (0..5) the URDF puts on an output; kServoCount if none.
constexpr uint8_t channel_of(PulseOutput output, uint8_t i = 0) {
  return i == kServoCount                        ? kServoCount
         : output_of_pin(kServoPin[i]) == output ? i
                                                 : channel_of(output, static_cast<uint8_t>(i + 1));
}

#define BRACCIO_FW_CHECK_OUTPUT(output)                                                \
  static_assert(channel_of(PulseOutput::output) < kServoCount,                         \
                "the URDF's <braccio:servo pin> leaves a shield pin unused or puts a " \
                "servo on a pin this firmware cannot pulse (allowed: 11 10 9 6 5 3)");
BRACCIO_FW_CHECK_OUTPUT(kOc1a)
BRACCIO_FW_CHECK_OUTPUT(kSoftPb4)
BRACCIO_FW_CHECK_OUTPUT(kSoftPh6)
BRACCIO_FW_CHECK_OUTPUT(kOc4a)
BRACCIO_FW_CHECK_OUTPUT(kOc3a)
BRACCIO_FW_CHECK_OUTPUT(kOc3c)
#undef BRACCIO_FW_CHECK_OUTPUT

// Pin 12 (PB6): the shield's servo power, through its soft-start MOSFET.
#define BRACCIO_POWER_PORT PORTB
#define BRACCIO_POWER_DDR DDRB
#define BRACCIO_POWER_BIT PB6

}  // namespace fw
}  // namespace braccio
