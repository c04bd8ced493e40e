#pragma once
// One arm's calibration as the firmware takes it (set_calibration): each servo's zero offset
// over the URDF's zero_deg, in centidegrees, and the hash both ends compare, so that a firmware
// whose floor guard judges another arm than the gateway plans for is not driven.

#include <stdint.h>

#include "braccio_fw/arm.h"

namespace braccio {
namespace fw {

/// <braccio:calibration max_servo_offset_deg> in centidegrees: every offset is within +-this.
constexpr int16_t kMaxServoOffsetCdeg = BRACCIO_MAX_SERVO_OFFSET_CDEG;

/// FNV-1a over the six offsets, each as two bytes, low byte first. All zero (the URDF's arm,
/// the state at boot) has a hash too, so "no calibration sent" is one calibration among others.
constexpr uint32_t offsets_hash(const int16_t* offset_cdeg) {
  uint32_t hash = 2166136261u;
  for (uint8_t i = 0; i < kServoCount; ++i) {
    const uint16_t bits = static_cast<uint16_t>(offset_cdeg[i]);
    hash = (hash ^ static_cast<uint8_t>(bits & 0xFFu)) * 16777619u;
    hash = (hash ^ static_cast<uint8_t>(bits >> 8)) * 16777619u;
  }
  return hash;
}

/// 0 if every offset is within +-kMaxServoOffsetCdeg, else the channel (1..6) of the first
/// that is not.
constexpr uint8_t offset_out_of_range(const int32_t* offset_cdeg) {
  for (uint8_t i = 0; i < kServoCount; ++i) {
    if (offset_cdeg[i] < -kMaxServoOffsetCdeg || offset_cdeg[i] > kMaxServoOffsetCdeg) {
      return static_cast<uint8_t>(i + 1);
    }
  }
  return 0;
}

}  // namespace fw
}  // namespace braccio
