#pragma once
// UART0 (the USB serial of the Mega) at 250000 baud, 8N1: exact at 16 MHz with U2X (UBRR 7),
// where 115200 is 2.1 % off. Interrupt-driven ring buffers both ways, so neither a reply
// burst nor a block arriving during a floor-guard check stalls the main loop; the ISRs are
// short so the servo edges' lead time covers them.

#include <stdint.h>

namespace braccio {
namespace fw {

void uart_init();
/// Copies up to `max` received bytes (oldest first) into out without removing them.
uint8_t uart_rx_peek(uint8_t* out, uint8_t max);
/// Removes `count` received bytes.
void uart_rx_drop(uint8_t count);
uint8_t uart_rx_count();
/// Bytes lost since the last call because the receive buffer was full.
uint8_t uart_take_rx_overflows();
/// Takes a received byte, if one is waiting, into the receive ring: for code that keeps
/// interrupts off for longer than a byte time (40 us), so the chip's 2-byte receive buffer
/// never overruns.
void uart_service_rx();
/// Queues a whole block for sending, or nothing (false) if it does not fit.
bool uart_tx_block(void* context, const uint8_t* block, uint8_t length);

}  // namespace fw
}  // namespace braccio
