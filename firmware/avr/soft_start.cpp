#include "soft_start.h"

#include <avr/interrupt.h>
#include <avr/io.h>

#include "board.h"

namespace braccio {
namespace fw {
namespace {

// Braccio.cpp: _softwarePWM(80, 450) until LOW_LIMIT_TIMEOUT 2000 ms, _softwarePWM(75, 430)
// until HIGH_LIMIT_TIMEOUT 6000 ms (soft_start_level 0), then HIGH. Timer0 is 8-bit, so each
// time is `repeats` CTC periods of `period` ticks (0.5 us).
struct Segment {
  uint8_t period;  // ticks, <= 256 (stored minus one in OCR0A)
  uint8_t repeats;
};
constexpr Segment kFirstOn = {160, 1};    // 80 us
constexpr Segment kFirstOff = {225, 4};   // 450 us
constexpr Segment kSecondOn = {150, 1};   // 75 us
constexpr Segment kSecondOff = {215, 4};  // 430 us
static_assert(kFirstOn.period * kFirstOn.repeats == 80 * kTicksPerUs &&
                  kFirstOff.period * kFirstOff.repeats == 450 * kTicksPerUs &&
                  kSecondOn.period * kSecondOn.repeats == 75 * kTicksPerUs &&
                  kSecondOff.period * kSecondOff.repeats == 430 * kTicksPerUs,
              "the library's times");
constexpr uint32_t kFirstStageEnd = 2000UL * 1000 * kTicksPerUs;
constexpr uint32_t kSecondStageEnd = 6000UL * 1000 * kTicksPerUs;

volatile bool g_ramping = false;
uint32_t g_elapsed = 0;  // ticks since the soft start began
uint8_t g_repeats_left = 0;
bool g_first_stage = true;  // of the on/off cycle under way

void start_segment(const Segment& segment) {
  OCR0A = static_cast<uint8_t>(segment.period - 1);
  g_repeats_left = segment.repeats;
  g_elapsed += static_cast<uint32_t>(segment.period) * segment.repeats;
}

}  // namespace

void soft_start_begin() {
  BRACCIO_POWER_PORT |= _BV(BRACCIO_POWER_BIT);  // the first "on" of the first stage
  BRACCIO_POWER_DDR |= _BV(BRACCIO_POWER_BIT);
  g_ramping = true;
  g_elapsed = 0;
  g_first_stage = true;
  TCCR0A = _BV(WGM01);  // CTC, TOP = OCR0A
  TCNT0 = 0;
  start_segment(kFirstOn);
  TIFR0 = _BV(OCF0A);
  TIMSK0 = _BV(OCIE0A);
  TCCR0B = _BV(CS01);  // prescaler 8: 0.5 us
}

bool soft_start_ramping() { return g_ramping; }

}  // namespace fw
}  // namespace braccio

using namespace braccio::fw;

ISR(TIMER0_COMPA_vect) {
  if (--g_repeats_left != 0) return;
  if (BRACCIO_POWER_PORT & _BV(BRACCIO_POWER_BIT)) {
    BRACCIO_POWER_PORT &= static_cast<uint8_t>(~_BV(BRACCIO_POWER_BIT));
    start_segment(g_first_stage ? kFirstOff : kSecondOff);
    return;
  }
  // The end of an off time: as the library, the stage is decided once per on/off cycle.
  BRACCIO_POWER_PORT |= _BV(BRACCIO_POWER_BIT);
  if (g_elapsed >= kSecondStageEnd) {
    TCCR0B = 0;  // on for good
    TIMSK0 = 0;
    g_ramping = false;
    return;
  }
  g_first_stage = g_elapsed < kFirstStageEnd;
  start_segment(g_first_stage ? kFirstOn : kSecondOn);
}
