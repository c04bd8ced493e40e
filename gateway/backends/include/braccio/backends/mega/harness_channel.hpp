#pragma once
// The gateway's end of the emulator's side channel (firmware/sim/HARNESS_CHANNEL.md): the records
// and their codec are the harness room's (braccio/harness/records.hpp), shared with the harness
// behind braccio-mega-sim; here is what only the gateway does with them.
//
// HarnessChannel is the gateway's reader: it connects to the socket the harness listens on,
// keeps the latest record (its own thread reads them), and fills the measured parts of a
// BackendState from it. send_harness_control() sends a control record (a fault on demand) to
// the emulator's control socket (--control PATH), which the harness opens with or without a
// scene. Only the MegaBackend uses them, when it runs the emulator.

#include <atomic>
#include <chrono>
#include <cstdint>
#include <deque>
#include <filesystem>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include "braccio/backends/backend.hpp"
#include "braccio/harness/records.hpp"
#include "braccio/model/arm_model.hpp"

namespace braccio::gateway {

/// Sends `control` to the harness listening at `socket_path`; the reason for a person if it
/// cannot (no harness there, the socket refused it), nothing once it is sent. Blocks at most
/// briefly (a local connect and one packet).
std::optional<std::string> send_harness_control(const std::filesystem::path& socket_path,
                                                const HarnessControl& control);

class HarnessChannel {
 public:
  /// Connects to the harness's socket; throws HarnessChannelError naming the path and why.
  explicit HarnessChannel(const std::filesystem::path& socket_path);
  ~HarnessChannel();
  HarnessChannel(const HarnessChannel&) = delete;
  HarnessChannel& operator=(const HarnessChannel&) = delete;

  /// The latest record, and how long ago (wall clock) it arrived; empty before the first.
  struct Latest {
    HarnessRecord record;
    std::chrono::steady_clock::duration age{};
  };
  std::optional<Latest> latest() const;
  std::uint64_t records_received() const { return received_; }
  std::uint64_t records_malformed() const { return malformed_; }

  /// A record older than this means the harness has stopped reporting.
  static constexpr std::chrono::milliseconds kStaleAfter{500};

  /// Fills `state` from the latest record: measured joints (servo degrees, through the model's
  /// calibration), the gripper's pose and opening, the objects and their grasp. A missing or
  /// stale record, a twin fault or servos without full power make the state unhealthy (unless it
  /// is already, with its own fault) saying which.
  ///
  /// The twin's latest frame is usually the one before the firmware's present frame (it is
  /// reported once the AVR has run through it), so the state is paired with the setpoint that
  /// frame played: the newest of `recently_played` whose pose the pulses meant (to 0.06 degree,
  /// their resolution) gives executed_seq and commanded. So the measured joints always belong to
  /// the setpoint reported, as on the twin backend, one frame later in wall time.
  void fill(const model::ArmModel& model, BackendState& state,
            const std::deque<Setpoint>& recently_played = {}) const;

 private:
  void read_loop();

  int fd_ = -1;
  std::filesystem::path path_;
  std::chrono::steady_clock::time_point opened_at_{};
  mutable std::mutex mutex_;
  std::optional<HarnessRecord> latest_;
  std::chrono::steady_clock::time_point latest_at_{};
  std::atomic<std::uint64_t> received_{0};
  std::atomic<std::uint64_t> malformed_{0};
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

}  // namespace braccio::gateway
