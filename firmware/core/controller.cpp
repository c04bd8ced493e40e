#include "braccio_fw/controller.h"

namespace braccio {
namespace fw {

Controller::Controller(BlockSink sink, void* sink_context)
    : sink_(sink), sink_context_(sink_context) {
  for (uint8_t i = 0; i < kServoCount; ++i) commanded_[i] = kServoHomeCdeg[i];
  calibration_hash_ = offsets_hash(offset_cdeg_);
}

uint8_t Controller::flags() const {
  return static_cast<uint8_t>(hold_flags_ | (soft_start_ ? kFlagSoftStart : 0) |
                              (link_seen_ ? kFlagLinkSeen : 0));
}

void Controller::send_block() {
  // Every block to the host carries the next seq expected from it, so each one acknowledges.
  const uint8_t length = writer_.finish(receiver_.expected_seq());
  if (length == 0 || !sink_(sink_context_, writer_.data(), length)) {
    ++command_errors_;
  } else {
    ++blocks_sent_;
  }
}

void Controller::send(uint8_t id, const int32_t* args, uint8_t argc) {
  writer_.begin();
  encode_message(writer_, id, args, argc);
  send_block();
}

namespace {
// identify_reply's arguments are constants: built at compile time into one array (static
// storage), so sending it copies nothing.
struct IdentityArgs {
  int32_t values[identify_reply_args::kCount] = {};
};
constexpr IdentityArgs identity_args() {
  using A = identify_reply_args;
  IdentityArgs a;
  a.values[A::version_major] = kVersionMajor;
  a.values[A::version_minor] = kVersionMinor;
  a.values[A::version_patch] = kVersionPatch;
  a.values[A::command_hash] = static_cast<int32_t>(kCommandTableHash);
  a.values[A::queue_capacity] = kQueueCapacity;
  a.values[A::frame_period_us] = static_cast<int32_t>(kFramePeriodUs);
  a.values[A::receive_window_bytes] = kReceiveWindowBytes;
  return a;
}
constexpr IdentityArgs kIdentityArgs = identity_args();
}  // namespace

void Controller::send_identity(uint8_t id) {
  send(id, kIdentityArgs.values, identify_reply_args::kCount);
}

void Controller::send_command_error(uint8_t code, uint8_t command_id) {
  using A = command_error_args;
  int32_t args[A::kCount];
  args[A::code] = code;
  args[A::command_id] = command_id;
  send(kMsg_command_error, args, A::kCount);
}

void Controller::send_banner() { send_identity(kMsg_banner); }

uint8_t Controller::receive(const uint8_t* rx, uint8_t length) {
  const LinkReceiver::Step step = receiver_.step(rx, length);
  const uint32_t sent_before = blocks_sent_;
  // Any good block feeds the watchdog, a repeat too: the host is there, retransmitting.
  if (step.well_formed) {
    link_seen_ = true;
    frames_since_block_ = 0;
  }
  if (step.action == LinkReceiver::Action::kDispatch) dispatch(rx + kBlockHeader, step.payload_len);
  // A block that was answered is acknowledged by its replies; an empty block is the ACK of one
  // that was not, or a NAK (its seq does not move), so a host can tell the two apart.
  const bool answered = blocks_sent_ != sent_before;
  if (step.action == LinkReceiver::Action::kNak ||
      (step.action == LinkReceiver::Action::kDispatch && !answered)) {
    writer_.begin();
    send_block();
  }
  return step.consumed;
}

void Controller::dispatch(const uint8_t* payload, uint8_t length) {
  uint8_t pos = 0;
  for (;;) {
    Message message;
    const DecodeResult r = decode_message(payload, length, &pos, &message);
    if (r == DecodeResult::kEnd) return;
    if (r != DecodeResult::kMessage) {
      ++command_errors_;
      send_command_error(r == DecodeResult::kUnknown ? kErrorUnknownCommand : kErrorTruncated,
                         message.id);
      return;  // the rest of the payload cannot be parsed
    }
    handle(message);
  }
}

void Controller::handle(const Message& message) {
  switch (message.id) {
    case kMsg_identify:
      send_identity(kMsg_identify_reply);
      return;
    case kMsg_get_status: {
      using A = status_args;
      int32_t args[A::kCount];
      args[A::frame] = static_cast<int32_t>(frame_);
      args[A::queue_depth] = queue_.size();
      args[A::last_played_frame] = static_cast<int32_t>(last_played_frame_);
      args[A::flags] = flags();
      args[A::uptime_ms] = static_cast<int32_t>(frame_ * (kFramePeriodUs / 1000));
      for (uint8_t i = 0; i < kServoCount; ++i) args[A::m1_cdeg + i] = commanded_[i];
      args[A::calibration_hash] = static_cast<int32_t>(calibration_hash_);
      send(kMsg_status, args, A::kCount);
      return;
    }
    case kMsg_get_counters: {
      using A = counters_args;
      int32_t args[A::kCount];
      args[A::bad_blocks] = static_cast<int32_t>(receiver_.bad_blocks());
      args[A::out_of_sequence] = static_cast<int32_t>(receiver_.out_of_sequence());
      args[A::naks_sent] = static_cast<int32_t>(receiver_.naks_sent());
      args[A::refused_setpoints] = static_cast<int32_t>(refused_);
      args[A::late_frames] = static_cast<int32_t>(late_frames_);
      args[A::watchdog_trips] = static_cast<int32_t>(watchdog_trips_);
      args[A::rx_overflows] = static_cast<int32_t>(rx_overflows_);
      args[A::command_errors] = static_cast<int32_t>(command_errors_);
      send(kMsg_counters, args, A::kCount);
      return;
    }
    case kMsg_queue_setpoint:
      queue_setpoint(message);
      return;
    case kMsg_flush_queue:
      queue_.clear();
      return;
    case kMsg_emergency_stop:
      hold(kHoldEstop, kFlagEstop);
      return;
    case kMsg_reset_hold:
      hold_flags_ = 0;
      return;
    case kMsg_set_calibration:
      set_calibration(message);
      return;
    default: {  // a response id sent to the firmware
      ++command_errors_;
      send_command_error(kErrorUnknownCommand, message.id);
      return;
    }
  }
}

void Controller::refuse(uint32_t frame, const Refusal& refusal) {
  ++refused_;
  using A = setpoint_refused_args;
  int32_t args[A::kCount];
  args[A::frame] = static_cast<int32_t>(frame);
  args[A::reason] = refusal.reason;
  args[A::channel] = refusal.channel;
  args[A::value] = refusal.value;
  args[A::limit] = refusal.limit;
  send(kMsg_setpoint_refused, args, A::kCount);
}

void Controller::queue_setpoint(const Message& message) {
  Setpoint setpoint;
  using A = queue_setpoint_args;
  setpoint.frame = static_cast<uint32_t>(message.args[A::frame]);
  Refusal refusal;
  // Out-of-range values are refused as joint limits, before they are narrowed to 16 bits.
  for (uint8_t i = 0; i < kServoCount; ++i) {
    const int32_t value = message.args[A::m1_cdeg + i];
    if (value < kServoLowCdeg[i] || value > kServoHighCdeg[i]) {
      refusal.reason = kRefusedJointLimit;
      refusal.channel = static_cast<uint8_t>(i + 1);
      refusal.value = value;
      refusal.limit = value < kServoLowCdeg[i] ? kServoLowCdeg[i] : kServoHighCdeg[i];
      refuse(setpoint.frame, refusal);
      return;
    }
    setpoint.cdeg[i] = static_cast<int16_t>(value);
  }
  if (hold_flags_ != 0) {
    refusal.reason = kRefusedHeld;
    refusal.value = hold_flags_;
    refuse(setpoint.frame, refusal);
    return;
  }
  // The pose the new one must follow: the last one queued, else the one held now.
  const bool after_queued = !queue_.empty();
  const uint32_t from_frame = after_queued ? queue_.back().frame : frame_;
  const int16_t* from = after_queued ? queue_.back().cdeg : commanded_;
  if (!frame_before(from_frame, setpoint.frame)) {
    refusal.reason = after_queued ? kRefusedOutOfOrder : kRefusedLate;
    refusal.value = static_cast<int32_t>(setpoint.frame);
    refusal.limit = static_cast<int32_t>(from_frame + 1);
    refuse(setpoint.frame, refusal);
    return;
  }
  if (queue_.full()) {
    refusal.reason = kRefusedQueueFull;
    refusal.value = queue_.size();
    refusal.limit = kQueueCapacity;
    refuse(setpoint.frame, refusal);
    return;
  }
  if (!within_joint_limits(setpoint.cdeg, &refusal) ||
      !within_speed_limits(from, from_frame, setpoint.cdeg, setpoint.frame, &refusal) ||
      !above_floor(setpoint.cdeg, offset_cdeg_, &refusal)) {
    refuse(setpoint.frame, refusal);
    return;
  }
  queue_.push(setpoint);
}

void Controller::set_calibration(const Message& message) {
  // The queued setpoints passed the floor guard of the calibration they were sent with.
  if (!queue_.empty()) {
    ++command_errors_;
    send_command_error(kErrorQueueNotEmpty, kMsg_set_calibration);
    return;
  }
  using A = set_calibration_args;
  if (offset_out_of_range(&message.args[A::m1_offset_cdeg]) != 0) {
    ++command_errors_;
    send_command_error(kErrorOutOfRange, kMsg_set_calibration);
    return;
  }
  for (uint8_t i = 0; i < kServoCount; ++i) {
    offset_cdeg_[i] = static_cast<int16_t>(message.args[A::m1_offset_cdeg + i]);
  }
  calibration_hash_ = offsets_hash(offset_cdeg_);
  const int32_t hash = static_cast<int32_t>(calibration_hash_);
  send(kMsg_calibration_set, &hash, calibration_set_args::kCount);
}

void Controller::hold(uint8_t reason, uint8_t flag) {
  queue_.clear();  // the arm stays at commanded_: nothing further plays, nothing goes limp
  hold_flags_ = static_cast<uint8_t>(hold_flags_ | flag);
  using A = hold_event_args;
  int32_t args[A::kCount];
  args[A::reason] = reason;
  args[A::frame] = static_cast<int32_t>(frame_);
  send(kMsg_hold_event, args, A::kCount);
}

void Controller::on_frame() {
  ++frame_;
  if (link_seen_ && (hold_flags_ & kFlagWatchdog) == 0 &&
      ++frames_since_block_ >= kWatchdogFrames) {
    ++watchdog_trips_;
    hold(kHoldWatchdog, kFlagWatchdog);
  }
  // A stale front (its frame passed while the firmware could not keep up) is dropped, not
  // played late.
  while (!queue_.empty() && frame_before(queue_.front().frame, frame_)) {
    ++late_frames_;
    queue_.pop();
  }
  if (!queue_.empty() && queue_.front().frame == frame_) {
    for (uint8_t i = 0; i < kServoCount; ++i) commanded_[i] = queue_.front().cdeg[i];
    last_played_frame_ = frame_;
    queue_.pop();
  }
}

}  // namespace fw
}  // namespace braccio
