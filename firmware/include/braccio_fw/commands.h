#pragma once
// The command table: every message of the link, in both directions, with its id and its
// arguments (all VLQ integers, units in their names). It is the protocol's documentation
// (firmware/PROTOCOL.md explains each) and its identity: kCommandTableHash is the FNV-1a hash
// of this table's text, sent in identify and the boot banner, so a host built from another
// table refuses the firmware. Changing a line here changes the hash.

#include <stdint.h>

#include "braccio_fw/link.h"

namespace braccio {
namespace fw {

// X(id, name, arg count, "argument names")
#define BRACCIO_FW_COMMANDS(X)                                                     \
  X(0, identify, 0, "")                                                            \
  X(1, get_status, 0, "")                                                          \
  X(2, get_counters, 0, "")                                                        \
  X(3, queue_setpoint, 7, "frame m1_cdeg m2_cdeg m3_cdeg m4_cdeg m5_cdeg m6_cdeg") \
  X(4, flush_queue, 0, "")                                                         \
  X(5, emergency_stop, 0, "")                                                      \
  X(6, reset_hold, 0, "")

#define BRACCIO_FW_RESPONSES(X)                                                              \
  X(32, banner, 7,                                                                           \
    "version_major version_minor version_patch command_hash queue_capacity frame_period_us " \
    "receive_window_bytes")                                                                  \
  X(33, identify_reply, 7,                                                                   \
    "version_major version_minor version_patch command_hash queue_capacity frame_period_us " \
    "receive_window_bytes")                                                                  \
  X(34, status, 11,                                                                          \
    "frame queue_depth last_played_frame flags uptime_ms m1_cdeg m2_cdeg m3_cdeg m4_cdeg "   \
    "m5_cdeg m6_cdeg")                                                                       \
  X(35, counters, 8,                                                                         \
    "bad_blocks out_of_sequence naks_sent refused_setpoints late_frames watchdog_trips "     \
    "rx_overflows command_errors")                                                           \
  X(36, setpoint_refused, 5, "frame reason channel value limit")                             \
  X(37, hold_event, 2, "reason frame")                                                       \
  X(38, command_error, 2, "code command_id")

enum MessageId : uint8_t {
#define BRACCIO_FW_ID(id, name, argc, args) kMsg_##name = id,
  BRACCIO_FW_COMMANDS(BRACCIO_FW_ID) BRACCIO_FW_RESPONSES(BRACCIO_FW_ID)
#undef BRACCIO_FW_ID
};

constexpr uint8_t kMaxArgs = 11;

/// Why a setpoint was refused (setpoint_refused.reason). channel is 1..6 for M1..M6 where a
/// servo is at fault; value and limit are in the reason's unit.
enum RefusalReason : uint8_t {
  kRefusedJointLimit = 1,  // value, limit: cdeg (the limit crossed, low or high)
  kRefusedSpeedLimit = 2,  // value: the step in cdeg, limit: the step allowed in cdeg
  kRefusedFloorGuard = 3,  // channel: 0; value: lowest z, limit: allowed z, both 0.1 mm
  kRefusedLate = 4,        // value: the setpoint's frame, limit: the first frame allowed
  kRefusedOutOfOrder = 5,  // value: the setpoint's frame, limit: the first frame allowed
  kRefusedQueueFull = 6,   // value: queue depth, limit: capacity
  kRefusedHeld = 7,        // value: the status flags holding the arm (e-stop, watchdog)
};

/// status.flags
enum StatusFlag : uint8_t {
  kFlagEstop = 1,      // emergency_stop received; holding until reset_hold
  kFlagWatchdog = 2,   // no valid block for the watchdog's time; holding until reset_hold
  kFlagSoftStart = 4,  // pin 12's soft start still ramping the servos' power
  kFlagLinkSeen = 8,   // a valid block has arrived since boot (the watchdog is armed)
};

/// hold_event.reason
enum HoldReason : uint8_t { kHoldEstop = 1, kHoldWatchdog = 2 };

/// command_error.code
enum CommandError : uint8_t {
  kErrorUnknownCommand = 1,  // command_id is not in the table
  kErrorTruncated = 2,       // the payload ends inside the command's arguments
  kErrorReplyDropped = 3,    // the transmit buffer was full (the host reads too slowly)
};

/// Arguments of message `id`, or -1 if the table has no such message.
int8_t message_arg_count(uint8_t id);

struct Message {
  uint8_t id = 0;
  uint8_t argc = 0;
  int32_t args[kMaxArgs] = {};
};

enum class DecodeResult : uint8_t { kMessage, kEnd, kUnknown, kTruncated };
/// Decodes the message at payload[*pos..length) and advances *pos past it. kEnd at the end of
/// the payload; kUnknown (out->id set) or kTruncated stop the payload's decoding.
DecodeResult decode_message(const uint8_t* payload, uint8_t length, uint8_t* pos, Message* out);

/// Appends one message to the writer's block (check writer.overflow()).
void encode_message(BlockWriter& writer, uint8_t id, const int32_t* args, uint8_t argc);

namespace detail {
constexpr uint32_t fnv1a(const char* text) {
  uint32_t hash = 2166136261u;
  for (; *text != 0; ++text) hash = (hash ^ static_cast<uint8_t>(*text)) * 16777619u;
  return hash;
}
constexpr uint8_t count_words(const char* text) {
  uint8_t words = 0;
  bool in_word = false;
  for (; *text != 0; ++text) {
    const bool space = *text == ' ';
    if (!space && !in_word) ++words;
    in_word = !space;
  }
  return words;
}
#define BRACCIO_FW_TEXT(id, name, argc, args) #id " " #name "(" args ");"
constexpr char kCommandTableText[] =
    BRACCIO_FW_COMMANDS(BRACCIO_FW_TEXT) BRACCIO_FW_RESPONSES(BRACCIO_FW_TEXT);
#undef BRACCIO_FW_TEXT
// Each line's arg count must match its argument names.
#define BRACCIO_FW_CHECK(id, name, argc, args) \
  static_assert(count_words(args) == argc, #name ": arg count and names disagree");
BRACCIO_FW_COMMANDS(BRACCIO_FW_CHECK)
BRACCIO_FW_RESPONSES(BRACCIO_FW_CHECK)
#undef BRACCIO_FW_CHECK
}  // namespace detail

/// The table's text ("0 identify();1 get_status();...") and its hash.
constexpr const char* kCommandTableText = detail::kCommandTableText;
constexpr uint32_t kCommandTableHash = detail::fnv1a(detail::kCommandTableText);

}  // namespace fw
}  // namespace braccio
