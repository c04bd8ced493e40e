#pragma once
// The firmware's logic, without hardware: the link's receiving end (ACK/NAK, dispatch of the
// command table), the setpoint queue played one per frame, the safety checks, the link
// watchdog, e-stop, and status. The AVR build drives it from its UART and frame interrupt;
// the host tests drive it with bytes and frame ticks.
//
// Holds never go limp: every fault keeps the last pose commanded (the pulses go on) and pin
// 12's servo power stays on.

#include <stdint.h>

#include "braccio_fw/calibration.h"
#include "braccio_fw/commands.h"
#include "braccio_fw/link.h"
#include "braccio_fw/queue.h"
#include "braccio_fw/safety.h"

namespace braccio {
namespace fw {

constexpr uint8_t kVersionMajor = 1;
constexpr uint8_t kVersionMinor = 0;
constexpr uint8_t kVersionPatch = 0;

/// Where the firmware's blocks go (the UART's transmit buffer on the AVR): all `length` bytes
/// or none; false if there is no room.
using BlockSink = bool (*)(void* context, const uint8_t* block, uint8_t length);

class Controller {
 public:
  Controller(BlockSink sink, void* sink_context);

  /// Sends the boot banner (once, after the UART is up).
  void send_banner();

  /// Handles the block at the start of rx[0..length): dispatches it and acknowledges, or
  /// NAKs, or drops garbage. Returns how many bytes the caller drops (0: wait for more).
  uint8_t receive(const uint8_t* rx, uint8_t length);

  /// One frame boundary: the frame counter advances, the watchdog counts, and the setpoint
  /// stamped with the new frame (if any) becomes the commanded pose.
  void on_frame();

  /// The pose to pulse from now on (servo centidegrees M1..M6).
  const int16_t* commanded() const { return commanded_; }
  uint32_t frame() const { return frame_; }
  uint8_t flags() const;
  uint8_t queue_depth() const { return queue_.size(); }
  /// The arm's servo zero offsets the floor guard judges with (all 0 from boot).
  const int16_t* servo_offsets_cdeg() const { return offset_cdeg_; }

  /// Facts only the hardware layer knows.
  void set_soft_start(bool ramping) { soft_start_ = ramping; }
  void count_late_frame() { ++late_frames_; }
  void count_rx_overflow() { ++rx_overflows_; }

 private:
  void dispatch(const uint8_t* payload, uint8_t length);
  void handle(const Message& message);
  void queue_setpoint(const Message& message);
  void set_calibration(const Message& message);
  void hold(uint8_t reason, uint8_t flag);
  void send_block();
  void send(uint8_t id, const int32_t* args, uint8_t argc);
  void send_identity(uint8_t id);
  void send_command_error(uint8_t code, uint8_t command_id);
  void refuse(uint32_t frame, const Refusal& refusal);

  BlockSink sink_;
  void* sink_context_;
  LinkReceiver receiver_;
  BlockWriter writer_;
  SetpointQueue queue_;
  int16_t commanded_[kServoCount];
  int16_t offset_cdeg_[kServoCount] = {};
  uint32_t calibration_hash_ = 0;
  uint32_t frame_ = 0;
  uint32_t last_played_frame_ = 0;
  uint32_t frames_since_block_ = 0;
  uint8_t hold_flags_ = 0;
  bool link_seen_ = false;
  bool soft_start_ = false;
  uint32_t refused_ = 0;
  uint32_t late_frames_ = 0;
  uint32_t watchdog_trips_ = 0;
  uint32_t rx_overflows_ = 0;
  uint32_t command_errors_ = 0;
  uint32_t blocks_sent_ = 0;
};

}  // namespace fw
}  // namespace braccio
