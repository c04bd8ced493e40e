#include "pulses.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/atomic.h>

#include "board.h"
#include "braccio_fw/pulse_width.h"
#include "uart.h"

namespace braccio {
namespace fw {
namespace {

constexpr uint8_t kOc1a = channel_of(PulseOutput::kOc1a);
constexpr uint8_t kOc3a = channel_of(PulseOutput::kOc3a);
constexpr uint8_t kOc3c = channel_of(PulseOutput::kOc3c);
constexpr uint8_t kOc4a = channel_of(PulseOutput::kOc4a);
constexpr uint8_t kSoftPb4 = channel_of(PulseOutput::kSoftPb4);
constexpr uint8_t kSoftPh6 = channel_of(PulseOutput::kSoftPh6);

// Ticks of the frame: the software pulses rise at kSoftRise; their compare interrupts come
// kLeadTicks before each edge (40 us: longer than the other ISRs here can hold them up back to
// back; 16 us was not, under simavr, while the soft start ran with the UART busy); the boundary
// comes at kBoundary, after the longest pulse (2400 us) of either kind has ended.
constexpr uint16_t kSoftRise = 200;
constexpr uint16_t kLeadTicks = 80;
constexpr uint16_t kBoundary = 6000;
static_assert(kSoftRise + kPulseMaxUs * kPulseTicksPerUs + kLeadTicks < kBoundary,
              "the boundary must come after every pulse");

volatile uint16_t g_staged[kServoCount];
volatile bool g_staged_new = false;
volatile uint8_t g_frames = 0;
// The software pins' fall ticks this frame (written at the boundary, read by their ISRs).
uint16_t g_pb4_fall = 0;
uint16_t g_ph6_fall = 0;

// Waits with interrupts off for Timer5 to reach `tick`. Until 4 us before it the UART's
// receiver is served meanwhile (a byte comes every 40 us and the chip buffers two); the last
// 4 us are a bare loop, so the edge follows the tick within a loop turn.
constexpr uint16_t kBareWaitTicks = 8;
inline void wait_for_tick(uint16_t tick) {
  const uint16_t serve_until = static_cast<uint16_t>(tick - kBareWaitTicks);
  while (static_cast<int16_t>(TCNT5 - serve_until) < 0) uart_service_rx();
  while (static_cast<int16_t>(TCNT5 - tick) < 0) {
  }
}

void apply_staged() {
  // Fast PWM holds the pin high for OCR + 1 ticks.
  OCR1A = static_cast<uint16_t>(g_staged[kOc1a] - 1);
  OCR3A = static_cast<uint16_t>(g_staged[kOc3a] - 1);
  OCR3C = static_cast<uint16_t>(g_staged[kOc3c] - 1);
  OCR4A = static_cast<uint16_t>(g_staged[kOc4a] - 1);
  g_pb4_fall = static_cast<uint16_t>(kSoftRise + g_staged[kSoftPb4]);
  g_ph6_fall = static_cast<uint16_t>(kSoftRise + g_staged[kSoftPh6]);
  OCR5B = static_cast<uint16_t>(g_pb4_fall - kLeadTicks);
  OCR5C = static_cast<uint16_t>(g_ph6_fall - kLeadTicks);
}

// Ends the software pulses whose fall is due within two lead times, in time order, so two
// falls close together are both made by whichever of their interrupts comes first.
void end_soft_pulses() {
  for (;;) {
    const bool pb4_high = (PORTB & _BV(PB4)) != 0;
    const bool ph6_high = (PORTH & _BV(PH6)) != 0;
    if (!pb4_high && !ph6_high) return;
    const uint16_t next =
        !ph6_high || (pb4_high && g_pb4_fall <= g_ph6_fall) ? g_pb4_fall : g_ph6_fall;
    if (static_cast<int16_t>(next - TCNT5) > static_cast<int16_t>(2 * kLeadTicks)) return;
    // Decided before the wait, so each port write follows the tick as closely as the rise's.
    const bool end_pb4 = pb4_high && g_pb4_fall == next;
    const bool end_ph6 = ph6_high && g_ph6_fall == next;
    wait_for_tick(next);
    if (end_pb4) PORTB &= static_cast<uint8_t>(~_BV(PB4));
    if (end_ph6) PORTH &= static_cast<uint8_t>(~_BV(PH6));
  }
}

}  // namespace

void pulses_stage(const int16_t* cdeg) {
  uint16_t ticks[kServoCount];  // the divisions outside the atomic block: they take 200 us
  for (uint8_t i = 0; i < kServoCount; ++i) ticks[i] = pulse_ticks(cdeg[i]);
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
    for (uint8_t i = 0; i < kServoCount; ++i) g_staged[i] = ticks[i];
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
  ICR1 = ICR3 = ICR4 = ICR5 = kFrameTicks - 1;
  // Mode 14 (fast PWM, TOP = ICRn); compare outputs cleared on match, set at BOTTOM.
  TCCR1A = _BV(COM1A1) | _BV(WGM11);
  TCCR3A = _BV(COM3A1) | _BV(COM3C1) | _BV(WGM31);
  TCCR4A = _BV(COM4A1) | _BV(WGM41);
  TCCR5A = _BV(WGM51);  // no compare outputs: interrupts only
  OCR4B = kBoundary;
  OCR5A = kSoftRise - kLeadTicks;
  TCNT1 = TCNT3 = TCNT4 = TCNT5 = 0;
  TIFR4 = _BV(OCF4B);
  TIFR5 = _BV(OCF5A) | _BV(OCF5B) | _BV(OCF5C);
  TIMSK4 = _BV(OCIE4B);
  TIMSK5 = _BV(OCIE5A) | _BV(OCIE5B) | _BV(OCIE5C);
  TCCR1B = _BV(WGM13) | _BV(WGM12) | _BV(CS11);  // prescaler 8: 0.5 us
  TCCR3B = _BV(WGM33) | _BV(WGM32) | _BV(CS31);
  TCCR4B = _BV(WGM43) | _BV(WGM42) | _BV(CS41);
  TCCR5B = _BV(WGM53) | _BV(WGM52) | _BV(CS51);
  GTCCR = 0;
}

}  // namespace fw
}  // namespace braccio

using namespace braccio::fw;

// The software-timed pins rise together at kSoftRise.
ISR(TIMER5_COMPA_vect) {
  wait_for_tick(kSoftRise);
  PORTB |= _BV(PB4);
  PORTH |= _BV(PH6);
}

ISR(TIMER5_COMPB_vect) { end_soft_pulses(); }
ISR(TIMER5_COMPC_vect) { end_soft_pulses(); }

// The frame boundary: every pulse is over; new widths for the next frame.
ISR(TIMER4_COMPB_vect) {
  if (g_staged_new) {
    apply_staged();
    g_staged_new = false;
  }
  ++g_frames;
}
