#pragma once
// What the firmware says it is (identify_reply, the boot banner) and the check that this
// gateway can drive it: the same command table (its hash) and the same firmware version.

#include <cstdint>
#include <string>

#include "braccio_fw/commands.h"

namespace braccio::gateway {

struct FirmwareIdentity {
  int version_major = 0;
  int version_minor = 0;
  int version_patch = 0;
  std::uint32_t command_hash = 0;
  int queue_capacity = 0;        // setpoints
  int frame_period_us = 0;       // the servo frame
  int receive_window_bytes = 0;  // unacknowledged bytes the firmware takes
};

/// From a banner or identify_reply message (7 arguments, in the command table's order).
FirmwareIdentity identity_from(const fw::Message& message);

/// The firmware this gateway was built with (firmware/, the same tree).
FirmwareIdentity expected_identity();

/// Empty if `firmware` can be driven by a gateway that expects `expected`; else why not, naming
/// both ("firmware 1.0.0 with command table 0x1234abcd, this gateway speaks 1.0.0 with
/// 0x89ef0123: flash this build's firmware (cmake --build ... --target flash)").
std::string identity_mismatch(const FirmwareIdentity& firmware, const FirmwareIdentity& expected);

std::string to_string(const FirmwareIdentity& identity);  // "1.0.0, command table 0x1234abcd"

}  // namespace braccio::gateway
