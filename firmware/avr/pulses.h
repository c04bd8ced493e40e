#pragma once
// The servo pulses: 50 Hz, 0.5 us resolution. Timers 1, 3, 4 and 5 run in fast PWM mode 14
// with TOP 39999 (20 ms), started together. Pins 11, 5, 3 and 6 are the compare outputs of
// Timers 1, 3 and 4. Pins 10 and 9 sit on Timer2, whose 8 bits cannot time a servo pulse, so
// their edges are made in software from Timer5's compare interrupts: each comes 40 us early
// and waits for the exact tick with interrupts off, so another ISR in the way delays the
// interrupt, not the edge. Timer4 compare B, after every pulse has ended, is the frame
// boundary: it writes the widths staged since the last one into the compare registers, which
// the chip double-buffers until the next period (simavr 1.6 does not, which is why the write
// waits until every pulse is over), so a new width never cuts a pulse short.

#include <stdint.h>

namespace braccio {
namespace fw {

/// Sets up the timers and pins and starts pulsing `cdeg` (servo centidegrees M1..M6).
void pulses_start(const int16_t* cdeg);
/// Stages new angles; they take effect at the next frame boundary.
void pulses_stage(const int16_t* cdeg);
/// Frame boundaries since start, modulo 256 (read by the main loop).
uint8_t pulses_frame_count();

}  // namespace fw
}  // namespace braccio
