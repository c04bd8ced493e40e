// The Braccio's firmware on the Arduino Mega 2560: pulses from boot at the home pose (every
// joint at 0), soft start on pin 12, the boot banner, then the controller fed by the UART and
// the frame boundary. The CPU sleeps between interrupts.

#include <avr/interrupt.h>
#include <avr/sleep.h>

#include "braccio_fw/controller.h"
#include "pulses.h"
#include "soft_start.h"
#include "uart.h"

using namespace braccio::fw;

namespace {

Controller g_controller(uart_tx_block, nullptr);

}  // namespace

int main() {
  pulses_start(g_controller.commanded());
  soft_start_begin();
  uart_init();
  sei();
  g_controller.send_banner();

  uint8_t frames_done = pulses_frame_count();
  uint8_t rx_waiting = 0;  // bytes of an incomplete block already looked at
  for (;;) {
    const uint8_t frames = static_cast<uint8_t>(pulses_frame_count() - frames_done);
    if (frames != 0) {
      for (uint8_t i = 0; i < frames; ++i) {
        if (i > 0) g_controller.count_late_frame();  // a boundary passed unhandled
        g_controller.on_frame();
      }
      frames_done = static_cast<uint8_t>(frames_done + frames);
      g_controller.set_soft_start(soft_start_ramping());
      pulses_stage(g_controller.commanded());
    }
    for (uint8_t lost = uart_take_rx_overflows(); lost != 0; --lost) {
      g_controller.count_rx_overflow();
    }
    if (uart_rx_count() != rx_waiting) {
      uint8_t bytes[kBlockMax];
      const uint8_t n = uart_rx_peek(bytes, sizeof bytes);
      const uint8_t consumed = g_controller.receive(bytes, n);
      uart_rx_drop(consumed);
      rx_waiting = consumed == 0 ? n : 0;
      continue;
    }
    // Sleep unless something arrived since the checks above; `sei; sleep` runs the sleep
    // before any interrupt, so a wake-up cannot be lost between the check and the sleep.
    cli();
    if (pulses_frame_count() == frames_done && uart_rx_count() == rx_waiting) {
      SMCR = _BV(SE);  // idle mode (SM = 0): the timers and the UART keep running
      sei();
      sleep_cpu();
      SMCR = 0;
    }
    sei();
  }
}
