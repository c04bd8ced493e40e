#include "braccio_fw/queue.h"

namespace braccio {
namespace fw {

bool SetpointQueue::push(const Setpoint& setpoint) {
  if (full()) return false;
  items_[(head_ + count_) % kQueueCapacity] = setpoint;
  ++count_;
  return true;
}

void SetpointQueue::pop() {
  if (empty()) return;
  head_ = static_cast<uint8_t>((head_ + 1) % kQueueCapacity);
  --count_;
}

}  // namespace fw
}  // namespace braccio
