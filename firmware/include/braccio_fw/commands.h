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

// X(id, name, (argument names)). Each message gets name##_args, an enum of its argument
// indices (status_args::queue_depth) and their count (status_args::kCount), so both ends read
// a message's layout by name from this one line.
#define BRACCIO_FW_COMMANDS(X)                                                        \
  X(0, identify, ())                                                                  \
  X(1, get_status, ())                                                                \
  X(2, get_counters, ())                                                              \
  X(3, queue_setpoint, (frame, m1_cdeg, m2_cdeg, m3_cdeg, m4_cdeg, m5_cdeg, m6_cdeg)) \
  X(4, flush_queue, ())                                                               \
  X(5, emergency_stop, ())                                                            \
  X(6, reset_hold, ())                                                                \
  X(7, set_calibration,                                                               \
    (m1_offset_cdeg, m2_offset_cdeg, m3_offset_cdeg, m4_offset_cdeg, m5_offset_cdeg,  \
     m6_offset_cdeg))

// The boot banner is an identify_reply sent unasked.
#define BRACCIO_FW_IDENTITY_ARGS                                                               \
  (version_major, version_minor, version_patch, command_hash, queue_capacity, frame_period_us, \
   receive_window_bytes)

#define BRACCIO_FW_RESPONSES(X)                                                                   \
  X(32, banner, BRACCIO_FW_IDENTITY_ARGS)                                                         \
  X(33, identify_reply, BRACCIO_FW_IDENTITY_ARGS)                                                 \
  X(34, status,                                                                                   \
    (frame, queue_depth, last_played_frame, flags, uptime_ms, m1_cdeg, m2_cdeg, m3_cdeg, m4_cdeg, \
     m5_cdeg, m6_cdeg, calibration_hash))                                                         \
  X(35, counters,                                                                                 \
    (bad_blocks, out_of_sequence, naks_sent, refused_setpoints, late_frames, watchdog_trips,      \
     rx_overflows, command_errors))                                                               \
  X(36, setpoint_refused, (frame, reason, channel, value, limit))                                 \
  X(37, hold_event, (reason, frame))                                                              \
  X(38, command_error, (code, command_id))                                                        \
  X(39, calibration_set, (calibration_hash))

// A table line's arguments as text, after the line's macros are expanded:
// "(frame, m1_cdeg)".
#define BRACCIO_FW_ARG_TEXT(args) BRACCIO_FW_ARG_TEXT_(args)
#define BRACCIO_FW_ARG_TEXT_(args) #args
#define BRACCIO_FW_UNPAREN(...) __VA_ARGS__

enum MessageId : uint8_t {
#define BRACCIO_FW_ID(id, name, args) kMsg_##name = id,
  BRACCIO_FW_COMMANDS(BRACCIO_FW_ID) BRACCIO_FW_RESPONSES(BRACCIO_FW_ID)
#undef BRACCIO_FW_ID
};

namespace detail {
/// The names in "(a, b, c)": 3; "()": 0.
constexpr uint8_t count_args(const char* text) {
  uint8_t names = 0;
  bool in_name = false;
  for (; *text != 0; ++text) {
    const bool separator = *text == '(' || *text == ')' || *text == ',' || *text == ' ';
    if (!separator && !in_name) ++names;
    in_name = !separator;
  }
  return names;
}
}  // namespace detail

// kBeforeFirst: the names start at 0, and a message without arguments is no empty enum.
#define BRACCIO_FW_ARG_ENUM(id, name, args)                                    \
  struct name##_args {                                                         \
    enum : int8_t { kBeforeFirst = -1, BRACCIO_FW_UNPAREN args };              \
    enum : uint8_t { kCount = detail::count_args(BRACCIO_FW_ARG_TEXT(args)) }; \
  };
BRACCIO_FW_COMMANDS(BRACCIO_FW_ARG_ENUM)
BRACCIO_FW_RESPONSES(BRACCIO_FW_ARG_ENUM)
#undef BRACCIO_FW_ARG_ENUM

constexpr uint8_t kMaxArgs = 12;
#define BRACCIO_FW_CHECK(id, name, args) \
  static_assert(name##_args::kCount <= kMaxArgs, #name ": more arguments than Message holds");
BRACCIO_FW_COMMANDS(BRACCIO_FW_CHECK)
BRACCIO_FW_RESPONSES(BRACCIO_FW_CHECK)
#undef BRACCIO_FW_CHECK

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
  kErrorOutOfRange = 4,      // an argument is outside its range (set_calibration's offsets)
  kErrorQueueNotEmpty = 5,   // set_calibration while setpoints judged by the old one wait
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
// The table's text lists arguments space-separated, "3 queue_setpoint(frame m1_cdeg);", as it
// did before the names were tokens, so the hash (and a flashed firmware) stays the same.
constexpr char kRawTableText[] =
#define BRACCIO_FW_TEXT(id, name, args) #id " " #name BRACCIO_FW_ARG_TEXT(args) ";"
    BRACCIO_FW_COMMANDS(BRACCIO_FW_TEXT) BRACCIO_FW_RESPONSES(BRACCIO_FW_TEXT);
#undef BRACCIO_FW_TEXT
struct TableText {
  char text[sizeof kRawTableText] = {};
};
constexpr TableText without_commas(const char* raw) {
  TableText out;
  uint16_t n = 0;
  for (; *raw != 0; ++raw) {
    const bool spare_space = *raw == ' ' && ((n > 0 && out.text[n - 1] == '(') || raw[1] == ')');
    if (*raw != ',' && !spare_space) out.text[n++] = *raw;
  }
  return out;
}
constexpr TableText kTableText = without_commas(kRawTableText);
}  // namespace detail

/// The table's text ("0 identify();1 get_status();...") and its hash.
constexpr const char* kCommandTableText = detail::kTableText.text;
constexpr uint32_t kCommandTableHash = detail::fnv1a(detail::kTableText.text);

}  // namespace fw
}  // namespace braccio
