#include "braccio/backends/mega/firmware_identity.hpp"

#include <cstdio>

#include "braccio_fw/arm.h"
#include "braccio_fw/controller.h"
#include "braccio_fw/queue.h"

namespace braccio::gateway {

FirmwareIdentity identity_from(const fw::Message& m) {
  using A = fw::identify_reply_args;  // the banner's arguments too
  FirmwareIdentity id;
  if (m.argc < A::kCount) return id;
  id.version_major = m.args[A::version_major];
  id.version_minor = m.args[A::version_minor];
  id.version_patch = m.args[A::version_patch];
  id.command_hash = static_cast<std::uint32_t>(m.args[A::command_hash]);
  id.queue_capacity = m.args[A::queue_capacity];
  id.frame_period_us = m.args[A::frame_period_us];
  id.receive_window_bytes = m.args[A::receive_window_bytes];
  return id;
}

FirmwareIdentity expected_identity() {
  return {fw::kVersionMajor,      fw::kVersionMinor,  fw::kVersionPatch,
          fw::kCommandTableHash,  fw::kQueueCapacity, static_cast<int>(fw::kFramePeriodUs),
          fw::kReceiveWindowBytes};
}

std::string to_string(const FirmwareIdentity& id) {
  char text[96];
  std::snprintf(text, sizeof text, "%d.%d.%d, command table 0x%08x", id.version_major,
                id.version_minor, id.version_patch, static_cast<unsigned>(id.command_hash));
  return text;
}

std::string identity_mismatch(const FirmwareIdentity& firmware, const FirmwareIdentity& expected) {
  const bool same_version = firmware.version_major == expected.version_major &&
                            firmware.version_minor == expected.version_minor &&
                            firmware.version_patch == expected.version_patch;
  const bool same_table = firmware.command_hash == expected.command_hash;
  if (same_version && same_table) {
    // The link's sizes come with the table; a firmware that changed them without the table
    // would still be driven wrongly.
    if (firmware.frame_period_us != expected.frame_period_us ||
        firmware.queue_capacity != expected.queue_capacity ||
        firmware.receive_window_bytes != expected.receive_window_bytes) {
      return "the firmware (" + to_string(firmware) + ") reports a servo frame of " +
             std::to_string(firmware.frame_period_us) + " us, a queue of " +
             std::to_string(firmware.queue_capacity) + " and a window of " +
             std::to_string(firmware.receive_window_bytes) + " bytes; this gateway expects " +
             std::to_string(expected.frame_period_us) + " us, " +
             std::to_string(expected.queue_capacity) + " and " +
             std::to_string(expected.receive_window_bytes) + ": flash this build's firmware";
    }
    return {};
  }
  return "the firmware is " + to_string(firmware) + ", this gateway speaks " + to_string(expected) +
         " (" + (same_table ? "the version differs" : "the command table differs") +
         "): flash this build's firmware (cmake --build BUILD --target flash)";
}

}  // namespace braccio::gateway
