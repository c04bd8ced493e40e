#pragma once
// Pin 12's soft start, as the Braccio library's begin() does it on shield V4 and later: the
// servos' power MOSFET is pulsed 80 us on / 450 us off for the first 2 s, then 75 / 430 us
// until 6 s, then left on for good. Timed by Timer0 (CTC, 0.5 us ticks, each time split into
// equal periods of at most 128 us), so the main loop is free meanwhile. Nothing switches pin 12 off
// afterwards: a fault holds the arm, it never drops it.

namespace braccio {
namespace fw {

void soft_start_begin();
bool soft_start_ramping();

}  // namespace fw
}  // namespace braccio
