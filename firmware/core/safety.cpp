#include "braccio_fw/safety.h"

namespace braccio {
namespace fw {

bool within_joint_limits(const int16_t* cdeg, Refusal* refusal) {
  for (uint8_t i = 0; i < kServoCount; ++i) {
    const bool low = cdeg[i] < kServoLowCdeg[i];
    if (low || cdeg[i] > kServoHighCdeg[i]) {
      refusal->reason = kRefusedJointLimit;
      refusal->channel = static_cast<uint8_t>(i + 1);
      refusal->value = cdeg[i];
      refusal->limit = low ? kServoLowCdeg[i] : kServoHighCdeg[i];
      return false;
    }
  }
  return true;
}

bool within_speed_limits(const int16_t* from, uint32_t from_frame, const int16_t* to,
                         uint32_t to_frame, Refusal* refusal) {
  const int32_t frames = static_cast<int32_t>(to_frame - from_frame);
  for (uint8_t i = 0; i < kServoCount; ++i) {
    int32_t step = static_cast<int32_t>(to[i]) - from[i];
    if (step < 0) step = -step;
    // Past 18000 cdeg every step is allowed; capping keeps the product in 32 bits.
    const int32_t allowed = frames > 18000 ? 18000 * max_step_cdeg(i) : frames * max_step_cdeg(i);
    if (step > allowed) {
      refusal->reason = kRefusedSpeedLimit;
      refusal->channel = static_cast<uint8_t>(i + 1);
      refusal->value = step;
      refusal->limit = allowed;
      return false;
    }
  }
  return true;
}

}  // namespace fw
}  // namespace braccio
