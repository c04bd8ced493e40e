#include "uart.h"

#include <avr/interrupt.h>
#include <avr/io.h>

#include "braccio_fw/link.h"

namespace braccio {
namespace fw {
namespace {

constexpr uint32_t kBaud = 250000;
constexpr uint16_t kUbrr = static_cast<uint16_t>(F_CPU / (8 * kBaud) - 1);  // U2X: 8 samples
static_assert(F_CPU / (8 * (kUbrr + 1)) == kBaud, "250000 baud must be exact");

// 256-byte rings indexed by uint8_t, so indices wrap by themselves; each has one writer.
uint8_t g_rx[256];
volatile uint8_t g_rx_head = 0;  // written by the RX ISR
volatile uint8_t g_rx_tail = 0;  // written by the main loop
volatile uint8_t g_rx_overflows = 0;
uint8_t g_tx[256];
volatile uint8_t g_tx_head = 0;  // written by the main loop
volatile uint8_t g_tx_tail = 0;  // written by the UDRE ISR
static_assert(2 * kReceiveWindowBytes < 255, "a window and its retransmission must fit the ring");

void take_received_byte() {
  const uint8_t byte = UDR0;
  const uint8_t head = g_rx_head;
  if (static_cast<uint8_t>(head + 1) == g_rx_tail) {
    ++g_rx_overflows;
    return;
  }
  g_rx[head] = byte;
  g_rx_head = static_cast<uint8_t>(head + 1);
}

}  // namespace

void uart_service_rx() {
  if (UCSR0A & _BV(RXC0)) take_received_byte();
}

void uart_init() {
  UBRR0 = kUbrr;
  UCSR0A = _BV(U2X0);
  UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);  // 8N1
  UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);
}

uint8_t uart_rx_count() { return static_cast<uint8_t>(g_rx_head - g_rx_tail); }

uint8_t uart_rx_peek(uint8_t* out, uint8_t max) {
  const uint8_t tail = g_rx_tail;
  uint8_t n = static_cast<uint8_t>(g_rx_head - tail);
  if (n > max) n = max;
  for (uint8_t i = 0; i < n; ++i) out[i] = g_rx[static_cast<uint8_t>(tail + i)];
  return n;
}

void uart_rx_drop(uint8_t count) { g_rx_tail = static_cast<uint8_t>(g_rx_tail + count); }

uint8_t uart_take_rx_overflows() {
  const uint8_t sreg = SREG;
  cli();
  const uint8_t n = g_rx_overflows;
  g_rx_overflows = 0;
  SREG = sreg;
  return n;
}

bool uart_tx_block(void*, const uint8_t* block, uint8_t length) {
  const uint8_t head = g_tx_head;
  const uint8_t used = static_cast<uint8_t>(head - g_tx_tail);
  if (static_cast<uint16_t>(used) + length > 255) return false;
  for (uint8_t i = 0; i < length; ++i) g_tx[static_cast<uint8_t>(head + i)] = block[i];
  g_tx_head = static_cast<uint8_t>(head + length);
  UCSR0B |= _BV(UDRIE0);
  return true;
}

}  // namespace fw
}  // namespace braccio

using namespace braccio::fw;

ISR(USART0_RX_vect) { take_received_byte(); }

ISR(USART0_UDRE_vect) {
  const uint8_t tail = g_tx_tail;
  if (tail == g_tx_head) {
    UCSR0B &= static_cast<uint8_t>(~_BV(UDRIE0));
    return;
  }
  UDR0 = g_tx[tail];
  g_tx_tail = static_cast<uint8_t>(tail + 1);
}
