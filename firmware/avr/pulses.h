#pragma once
// The servo pulses: 50 Hz, 0.5 us resolution. Timers 1, 3 and 4 (fast PWM, mode 14, TOP
// 39999) drive pins 11, 5, 3 and 6 from their compare outputs; pins 10 and 9 sit on Timer2,
// whose 8 bits cannot time a servo pulse, so their edges are made in software from Timer5
// (CTC, the same 20 ms period, started in step with the others): its compare A interrupt
// comes a little early and waits for the exact tick with interrupts off, so another ISR in
// the way delays the interrupt, not the edge. Timer5 compare C, after every pulse has ended,
// is the frame boundary: it applies the widths staged since the last one, so a new width never
// cuts a pulse short (simavr 1.6 does not double-buffer OCRnx in PWM modes; the chip does).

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
