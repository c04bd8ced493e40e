#pragma once
// The api room: what the server and every client share about the wire, and nothing else.
//
// Owns: wire framing (wire_frame.hpp), the protocol constants below, the API's Error builder
// (error.hpp) and the helpers on the API's own enums (job_states.hpp). It speaks only the
// generated messages of proto/braccio/v1/api.proto; it knows nothing of the arm, the planner,
// the backends or the server. May call: protobuf. Everything else in the gateway, and the
// client library, may include it.

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <string_view>

namespace braccio::gateway {

inline constexpr std::uint32_t kProtocolVersion = 1;

/// Telemetry subscriptions: Subscribe.rate_hz must lie in this range.
inline constexpr std::uint32_t kMinTelemetryRateHz = 1;
inline constexpr std::uint32_t kMaxTelemetryRateHz = 100;

/// Free text the gateway keeps and repeats (Hello.client_name, JobSpec.label), in bytes.
inline constexpr std::size_t kMaxClientNameBytes = 64;
inline constexpr std::size_t kMaxLabelBytes = 256;

/// A name the gateway keeps as one word, for a command line and a log (a token's, a pose's):
/// 1..64 printable ASCII characters, no spaces.
inline bool is_one_word_name(std::string_view name) {
  return !name.empty() && name.size() <= 64 &&
         std::all_of(name.begin(), name.end(), [](char c) { return c > ' ' && c < 127; });
}

}  // namespace braccio::gateway
