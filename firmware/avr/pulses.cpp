#include "pulses.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/atomic.h>

#include "board.h"
#include "braccio_fw/pulse_width.h"

namespace braccio {
namespace fw {
namespace {

constexpr uint8_t kOc1a = channel_of(PulseOutput::kOc1a);
constexpr uint8_t kOc3a = channel_of(PulseOutput::kOc3a);
constexpr uint8_t kOc3c = channel_of(PulseOutput::kOc3c);
constexpr uint8_t kOc4a = channel_of(PulseOutput::kOc4a);
constexpr uint8_t kSoftPb4 = channel_of(PulseOutput::kSoftPb4);
constexpr uint8_t kSoftPh6 = channel_of(PulseOutput::kSoftPh6);

// Timer5 ticks of the frame: the software pulses rise at kSoftRise; compare A is set
// kLeadTicks before each edge (16 us: longer than any other ISR here); the frame boundary
// comes at kBoundary, after the longest pulse (2400 us) of either kind has ended.
constexpr uint16_t kSoftRise = 200;
constexpr uint16_t kLeadTicks = 32;
constexpr uint16_t kBoundary = 6000;
static_assert(kSoftRise + kPulseMaxUs * kPulseTicksPerUs + kLeadTicks < kBoundary,
              "the boundary must come after every pulse");

volatile uint16_t g_staged[kServoCount];
volatile bool g_staged_new = false;
volatile uint8_t g_frames = 0;
// Owned by the Timer5 ISRs once started.
uint16_t g_soft_pb4_fall = 0;
uint16_t g_soft_ph6_fall = 0;
bool g_soft_falling = false;

inline void wait_for_tick(uint16_t tick) {
  while (static_cast<int16_t>(TCNT5 - tick) < 0) {
  }
}

void apply_staged() {
  // Fast PWM holds the pin high for OCR + 1 ticks.
  OCR1A = static_cast<uint16_t>(g_staged[kOc1a] - 1);
  OCR3A = static_cast<uint16_t>(g_staged[kOc3a] - 1);
  OCR3C = static_cast<uint16_t>(g_staged[kOc3c] - 1);
  OCR4A = static_cast<uint16_t>(g_staged[kOc4a] - 1);
  g_soft_pb4_fall = static_cast<uint16_t>(kSoftRise + g_staged[kSoftPb4]);
  g_soft_ph6_fall = static_cast<uint16_t>(kSoftRise + g_staged[kSoftPh6]);
}

}  // namespace

void pulses_stage(const int16_t* cdeg) {
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
    for (uint8_t i = 0; i < kServoCount; ++i) g_staged[i] = pulse_ticks(cdeg[i]);
    g_staged_new = true;
  }
}

uint8_t pulses_frame_count() { return g_frames; }

void pulses_start(const int16_t* cdeg) {
  for (uint8_t i = 0; i < kServoCount; ++i) g_staged[i] = pulse_ticks(cdeg[i]);
  apply_staged();
  // Outputs low until their timer drives them.
  PORTB &= static_cast<uint8_t>(~(_BV(PB5) | _BV(PB4)));
  PORTH &= static_cast<uint8_t>(~(_BV(PH6) | _BV(PH3)));
  PORTE &= static_cast<uint8_t>(~(_BV(PE3) | _BV(PE5)));
  DDRB |= _BV(PB5) | _BV(PB4);
  DDRH |= _BV(PH6) | _BV(PH3);
  DDRE |= _BV(PE3) | _BV(PE5);

  // Hold every prescaler while the timers are set up, then release them together.
  GTCCR = _BV(TSM) | _BV(PSRSYNC);
  ICR1 = ICR3 = ICR4 = kFrameTicks - 1;
  TCCR1A = _BV(COM1A1) | _BV(WGM11);  // mode 14, OC1A cleared on match, set at BOTTOM
  TCCR3A = _BV(COM3A1) | _BV(COM3C1) | _BV(WGM31);
  TCCR4A = _BV(COM4A1) | _BV(WGM41);
  TCCR5A = 0;  // mode 12 (CTC, TOP = ICR5): OCR5x are not buffered, so ISRs can move them
  ICR5 = kFrameTicks - 1;
  OCR5A = kSoftRise - kLeadTicks;
  OCR5C = kBoundary;
  TCNT1 = TCNT3 = TCNT4 = TCNT5 = 0;
  TIFR5 = _BV(OCF5A) | _BV(OCF5B) | _BV(OCF5C);
  TIMSK5 = _BV(OCIE5A) | _BV(OCIE5C);
  TCCR1B = _BV(WGM13) | _BV(WGM12) | _BV(CS11);  // prescaler 8: 0.5 us
  TCCR3B = _BV(WGM33) | _BV(WGM32) | _BV(CS31);
  TCCR4B = _BV(WGM43) | _BV(WGM42) | _BV(CS41);
  TCCR5B = _BV(WGM53) | _BV(WGM52) | _BV(CS51);
  GTCCR = 0;
}

}  // namespace fw
}  // namespace braccio

using namespace braccio::fw;

// The software-timed pins: rise together at kSoftRise, fall each at its own tick.
ISR(TIMER5_COMPA_vect) {
  if (!g_soft_falling) {
    wait_for_tick(kSoftRise);
    PORTB |= _BV(PB4);
    PORTH |= _BV(PH6);
    g_soft_falling = true;
  }
  for (;;) {
    const bool pb4_high = (PORTB & _BV(PB4)) != 0;
    const bool ph6_high = (PORTH & _BV(PH6)) != 0;
    if (!pb4_high && !ph6_high) {
      g_soft_falling = false;
      OCR5A = kSoftRise - kLeadTicks;  // next frame
      return;
    }
    const uint16_t next = !ph6_high || (pb4_high && g_soft_pb4_fall <= g_soft_ph6_fall)
                              ? g_soft_pb4_fall
                              : g_soft_ph6_fall;
    if (static_cast<int16_t>(next - TCNT5) > static_cast<int16_t>(2 * kLeadTicks)) {
      OCR5A = static_cast<uint16_t>(next - kLeadTicks);
      return;
    }
    wait_for_tick(next);
    if (pb4_high && g_soft_pb4_fall == next) PORTB &= static_cast<uint8_t>(~_BV(PB4));
    if (ph6_high && g_soft_ph6_fall == next) PORTH &= static_cast<uint8_t>(~_BV(PH6));
  }
}

// The frame boundary: every pulse is over; new widths for the next frame.
ISR(TIMER5_COMPC_vect) {
  if (g_staged_new) {
    apply_staged();
    g_staged_new = false;
  }
  ++g_frames;
}
