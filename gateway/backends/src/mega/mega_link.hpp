#pragma once
// MegaLink: the Mega backend's io thread. It connects (a serial device, or a fresh emulator
// and its pty: boot banner, identify, refusing a mismatched firmware, then the arm's
// calibration, driving only a firmware whose calibration hash is the arm's), then runs the link: a
// status once a servo frame and counters once a second, the setpoints handed to the
// SetpointStreamer and its blocks to HostLink, the firmware's frame clock, and one BackendState
// per firmware frame. A lost link (no answer for 500 ms, a restarted firmware, an I/O error)
// is reported and connected again. run() is the io thread's body; request_stop() and
// wait_first_outcome() are the other threads'; everything else runs on the io thread.
// mega_link.cpp connects, mega_link_running.cpp runs the connection.

#include <array>
#include <boost/asio/steady_timer.hpp>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <exception>
#include <memory>
#include <mutex>
#include <string>

#include "braccio/backends/backend.hpp"
#include "braccio/backends/mega/device_open_diagnosis.hpp"
#include "braccio/backends/mega/firmware_identity.hpp"
#include "braccio/backends/mega/mega_config.hpp"
#include "braccio/backends/mega/setpoint_streamer.hpp"
#include "braccio_fw/host_link.h"
#include "link_report.hpp"
#include "serial_transport.hpp"

namespace braccio::gateway {

class EmulatorProcess;
class HarnessChannel;
class ShadowTwin;

/// What the Backend's callers and the io thread share, under `mutex`.
struct LinkShared {
  mutable std::mutex mutex;
  std::deque<Setpoint> pending;  // pushed, not yet sent to the firmware
  std::size_t in_firmware = 0;   // sent and not yet played
  bool hold_requested = false;
  std::string emulator_control;  // the running emulator's control socket
  model::ServoDegrees last_commanded{};
  BackendState latest;
};

class MegaLink {
 public:
  /// How long start() may wait: the emulator printing its pty, the banner wait, identify.
  static constexpr auto kEmulatorStartTimeout = std::chrono::seconds(10);

  /// `shadow` may be null; everything given must outlive the link.
  MegaLink(const model::ArmModel& model, const MegaBackendConfig& config, ShadowTwin* shadow,
           LinkShared& shared, Backend::StateCallback on_state);
  ~MegaLink();

  /// The io thread's body, until request_stop().
  void run();
  /// From another thread: hold the arm, close the port, stop the emulator, end run().
  void request_stop();
  /// Blocks until the first connection is identified or has failed, or `timeout` passes.
  void wait_first_outcome(std::chrono::milliseconds timeout);

 private:
  enum class Phase { kClosed, kWaitBanner, kIdentifying, kCalibrating, kRunning, kRefused };

  double now_s() const;
  std::string device_name() const;
  void report_first_outcome();
  model::ServoDegrees last_commanded() const;

  void on_tick();
  void open_link(double now);
  /// The open (or the emulator's start) threw `e`: says why, at the pace of open_pacer_.
  void open_failed(double now, const std::exception& e);
  void send_identify(double now);
  void on_identity(const fw::Message& m, double now);
  void on_calibration_set(std::uint32_t firmware_hash, double now);
  /// Closes the link and waits kRefusedRetryS before trying again: a firmware not to drive.
  void refuse(double now, const std::string& why);
  void lose(double now, const std::string& why);
  void close_port();

  void on_bytes(const std::uint8_t* data, std::size_t n, double now);
  void on_message(const fw::Message& m, double now);
  void serve(double now);
  void on_status(const fw::Message& m, double now);
  void emit(double now, const model::ServoDegrees& commanded);

  const model::ArmModel& model_;
  const MegaBackendConfig& config_;
  ShadowTwin* const shadow_;
  LinkShared& shared_;
  const Backend::StateCallback on_state_;

  boost::asio::io_context io_{1};
  SerialTransport transport_;
  boost::asio::steady_timer tick_;
  const std::chrono::steady_clock::time_point epoch_;
  std::unique_ptr<EmulatorProcess> emulator_;
  std::unique_ptr<HarnessChannel> harness_;  // the emulator's twin, when it has a scene
  std::unique_ptr<fw::HostLink> host_;       // this connection's end of the link
  std::uint64_t connection_ = 0;             // a message that closed the link ends its block
  bool stopping_ = false;

  Phase phase_ = Phase::kClosed;
  std::string device_;
  std::string fault_ = "not connected yet";
  std::string firmware_hold_;  // a hold the firmware took by itself, reported once
  FirmwareIdentity identity_;
  // The arm's calibration as the firmware takes it (model_'s servo offsets) and its hash.
  std::array<std::int32_t, model::kJointCount> offsets_cdeg_{};
  std::uint32_t calibration_hash_ = 0;
  double calibration_sent_at_ = 0.0;
  double retry_at_ = 0.0;
  OpenRetryPacer open_pacer_;
  double opened_at_ = 0.0;
  double identify_sent_at_ = 0.0;
  double last_rx_at_ = 0.0;
  double status_asked_s_ = -1e9;
  double counters_asked_s_ = -1e9;
  double last_emit_s_ = -1e9;

  // The firmware's clock: its frame at a status, and when (host seconds) that frame held.
  bool clock_known_ = false;
  std::uint32_t status_frame_ = 0;
  double status_at_s_ = 0.0;
  std::uint32_t last_emitted_frame_ = 0;

  SetpointStreamer streamer_;
  std::uint64_t executed_seq_ = 0;
  std::deque<Setpoint> recently_played_;  // with a harness: to pair its frames with setpoints
  std::string refusal_;                   // the first since the last state
  std::int64_t frames_emitted_ = 0;
  LinkTotals totals_;

  std::mutex outcome_mutex_;
  std::condition_variable outcome_cv_;
  bool first_outcome_ = false;
};

}  // namespace braccio::gateway
