#pragma once
// The setpoint queue: setpoints stamped with the frame they play in, strictly increasing.
// The controller plays the front one when the frame counter reaches its stamp; when the queue
// is empty the arm holds the last pose played.

#include <stdint.h>

#include "braccio_fw/arm.h"

namespace braccio {
namespace fw {

struct Setpoint {
  uint32_t frame = 0;
  int16_t cdeg[kServoCount] = {};
};

/// 32 frames = 640 ms ahead: more than the host needs to ride out a retransmission (25 ms..),
/// and 512 bytes of the 2 KB RAM budget.
constexpr uint8_t kQueueCapacity = 32;

/// Frame stamps wrap after 2^32 frames (2.7 years at 50 Hz); compare them as Klipper compares
/// clocks: a is before b if the difference, as signed, is negative.
inline bool frame_before(uint32_t a, uint32_t b) { return static_cast<int32_t>(a - b) < 0; }

class SetpointQueue {
 public:
  bool empty() const { return count_ == 0; }
  bool full() const { return count_ == kQueueCapacity; }
  uint8_t size() const { return count_; }
  const Setpoint& front() const { return items_[head_]; }
  const Setpoint& back() const { return items_[(head_ + count_ - 1) % kQueueCapacity]; }
  /// False (and nothing stored) when full.
  bool push(const Setpoint& setpoint);
  void pop();
  void clear() { head_ = count_ = 0; }

 private:
  Setpoint items_[kQueueCapacity];
  uint8_t head_ = 0;
  uint8_t count_ = 0;
};

}  // namespace fw
}  // namespace braccio
