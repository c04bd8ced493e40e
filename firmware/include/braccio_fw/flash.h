#pragma once
// Constant tables that live in flash on the AVR (its .rodata would otherwise be copied to RAM)
// and in ordinary memory on the host.

#include <stddef.h>
#include <string.h>

#if defined(__AVR__)
#include <avr/pgmspace.h>
#define BRACCIO_FW_FLASH PROGMEM
#else
#define BRACCIO_FW_FLASH
#endif

namespace braccio {
namespace fw {

inline void flash_read(void* dst, const void* src, size_t bytes) {
#if defined(__AVR__)
  memcpy_P(dst, src, bytes);
#else
  memcpy(dst, src, bytes);
#endif
}

}  // namespace fw
}  // namespace braccio
