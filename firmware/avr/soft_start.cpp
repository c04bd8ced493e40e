#include "soft_start.h"

#include <avr/interrupt.h>
#include <avr/io.h>

#include "board.h"

namespace braccio {
namespace fw {
namespace {

// Braccio.cpp: _softwarePWM(80, 450) until LOW_LIMIT_TIMEOUT 2000 ms, _softwarePWM(75, 430)
// until HIGH_LIMIT_TIMEOUT 6000 ms (soft_start_level 0), then HIGH. In 0.5 us ticks.
constexpr uint32_t kFirstStageEnd = 2000UL * 1000 * kTicksPerUs;
constexpr uint32_t kSecondStageEnd = 6000UL * 1000 * kTicksPerUs;
constexpr uint16_t kFirstHigh = 80 * kTicksPerUs, kFirstLow = 450 * kTicksPerUs;
constexpr uint16_t kSecondHigh = 75 * kTicksPerUs, kSecondLow = 430 * kTicksPerUs;

volatile bool g_ramping = false;
uint32_t g_elapsed = 0;  // ticks since the soft start began
uint16_t g_low_ticks = kFirstLow;

void schedule_after(uint16_t ticks) {
  uint16_t next = static_cast<uint16_t>(OCR5B + ticks);
  if (next >= kFrameTicks) next = static_cast<uint16_t>(next - kFrameTicks);
  OCR5B = next;
  g_elapsed += ticks;
}

}  // namespace

void soft_start_begin() {
  BRACCIO_POWER_PORT |= _BV(BRACCIO_POWER_BIT);  // the first "on" of the first stage
  BRACCIO_POWER_DDR |= _BV(BRACCIO_POWER_BIT);
  g_ramping = true;
  g_elapsed = 0;
  g_low_ticks = kFirstLow;
  OCR5B = TCNT5;
  schedule_after(kFirstHigh);
  TIFR5 = _BV(OCF5B);
  TIMSK5 |= _BV(OCIE5B);
}

bool soft_start_ramping() { return g_ramping; }

}  // namespace fw
}  // namespace braccio

using namespace braccio::fw;

ISR(TIMER5_COMPB_vect) {
  if (BRACCIO_POWER_PORT & _BV(BRACCIO_POWER_BIT)) {
    BRACCIO_POWER_PORT &= static_cast<uint8_t>(~_BV(BRACCIO_POWER_BIT));
    schedule_after(g_low_ticks);
    return;
  }
  // The end of an off time: as the library, the stage is decided once per on/off cycle.
  BRACCIO_POWER_PORT |= _BV(BRACCIO_POWER_BIT);
  if (g_elapsed >= kSecondStageEnd) {
    TIMSK5 &= static_cast<uint8_t>(~_BV(OCIE5B));  // on for good
    g_ramping = false;
    return;
  }
  const bool first = g_elapsed < kFirstStageEnd;
  g_low_ticks = first ? kFirstLow : kSecondLow;
  schedule_after(first ? kFirstHigh : kSecondHigh);
}
