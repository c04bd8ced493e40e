#pragma once
// The side channel's byte layouts as tables, in the order firmware/sim/HARNESS_CHANNEL.md
// gives them: the codec (records.cpp) takes its sizes from here, and
// tests/gateway/harness_records_test.cpp fails when the document's tables say otherwise.

#include <cstddef>
#include <string_view>

namespace braccio::gateway::harness_layout {

/// One row: `count` values of `type`, `bytes` each; bytes 0 is text whose length the field
/// before gives ("n" in the document). `field` is how the document's row begins.
struct Field {
  std::size_t bytes;
  std::size_t count;
  std::string_view type;
  std::string_view field;
};

inline constexpr Field kRecordFields[] = {
    {4, 1, "u32", "magic"},
    {2, 1, "u16", "version"},
    {2, 1, "u16", "object count"},
    {8, 1, "u64", "AVR cycle"},
    {4, 1, "u32", "the twin's frame number"},
    {1, 1, "u8", "flags"},
    {8, 1, "f64", "servo power"},
    {8, 6, "f64", "the command the pulses meant"},
    {8, 6, "f64", "the twin's measured joints"},
    {8, 1, "f64", "the gripper's opening"},
    {8, 7, "f64", "the gripper centre's pose"},
    {2, 1, "u16", "length of the twin's fault text"},
    {0, 0, "bytes", "the fault text"},
};
inline constexpr Field kObjectFields[] = {
    {1, 1, "u8", "name length"},
    {0, 0, "bytes", "name"},
    {8, 7, "f64", "pose"},
    {1, 1, "u8", "grasp"},
};
inline constexpr Field kControlHeaderFields[] = {
    {4, 1, "u32", "magic"},
    {2, 1, "u16", "version"},
    {1, 1, "u8", "kind"},
};
// After the header, by kind: the link kinds and clear, a servo stall, an object slip.
inline constexpr Field kLinkControlFields[] = {
    {8, 1, "f64", "duration"},
    {8, 1, "f64", "noise: fraction of bytes corrupted"},
    {8, 1, "f64", "noise: fraction of bytes dropped"},
};
inline constexpr Field kStallControlFields[] = {
    {1, 1, "u8", "the servo"},
};
inline constexpr Field kSlipControlFields[] = {
    {8, 1, "f64", "the object's new friction coefficient"},
    {1, 1, "u8", "name length"},
    {0, 0, "bytes", "the object's name"},
};

/// The bytes of a table's fixed-size rows.
template <std::size_t N>
constexpr std::size_t fixed_bytes(const Field (&fields)[N]) {
  std::size_t n = 0;
  for (const Field& f : fields) n += f.bytes * f.count;
  return n;
}

}  // namespace braccio::gateway::harness_layout
