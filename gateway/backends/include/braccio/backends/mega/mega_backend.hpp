#pragma once
// MegaBackend: the Backend on the Braccio's Arduino Mega, over its serial link
// (firmware/PROTOCOL.md), or on the same firmware in simavr (braccio-mega-sim as a child).
//
// Its own io thread (mega_link.hpp) runs the serial link (serial_transport.hpp: 8N1, 250000
// baud) and one state machine: open the port; wait for the boot banner (a real Mega resets on
// open and its bootloader takes any byte of its first second: nothing is sent before the
// banner, or 2 s); identify, refusing a firmware whose version or command table differs from
// this build's; then stream setpoints to the firmware's queue, stamped with its frame counter
// (setpoint_streamer.hpp: a run's first setpoint 4..20 frames ahead, as the measured round
// trip and retransmissions ask, 6, 120 ms, on a clean line; the rest streamed on up to 25
// frames, 500 ms, ahead as the window of HostLink allows); and ask for status once a frame.
// Each status with a new frame is one BackendState: the firmware's commanded pose, the seq of
// the setpoint it last played (the streamer keeps which seq it stamped for which frame),
// refusals from the firmware's reports, and the link's health (link_report.hpp). The arm
// cannot be measured: no joints, no grasp, no objects.
//
// Faults: no answer for 500 ms is a lost link: the state turns unhealthy with the reason (the
// job engine fails the running job; the firmware's own watchdog holds the arm), and the backend
// closes the port and connects again by itself (restarting the emulator, which then boots as a
// board does on open), healthy again once identified. hold() is the firmware's flush_queue:
// the arm holds the pose it is at, powered; nothing here makes it go limp.
//
// Preflight (config preflight: true, the default): dry_run() runs a job on a fresh twin copy of
// the cell (cell_twin.hpp), on the caller's thread, sharing nothing with the io thread.
//
// The shadow twin (config shadow: true, the default, and no physics behind the firmware): the
// io thread hands each status's commanded pose to a ShadowTwin (shadow_twin.hpp) and fills
// every state's objects with its prediction (ObjectReport::predicted, maybe a frame or two
// old); capabilities() then say predicted_object_poses and predicted_grasp_state, never the
// measured ones, and scene_objects() are the shadow's cell.

#include <memory>
#include <thread>

#include "braccio/backends/backend.hpp"
#include "braccio/backends/mega/mega_config.hpp"
#include "braccio/backends/mega/setpoint_streamer.hpp"

namespace braccio::gateway {

class CellTwin;
class MegaLink;
struct LinkShared;
class ShadowTwin;

class MegaBackend final : public Backend {
 public:
  /// Nothing is opened until start(). The model must outlive the backend.
  MegaBackend(const model::ArmModel& model, const MegaBackendConfig& config);
  ~MegaBackend() override;

  BackendKind kind() const override { return BackendKind::kMega; }
  std::string description() const override;
  /// Nothing on a board; with the emulator's twin (emulator.scene) everything the twin measures.
  BackendCapabilities capabilities() const override;
  std::vector<std::string> object_names() const override;
  std::vector<SceneObject> scene_objects() const override;
  double servo_frame_s() const override { return kServoFrameS; }

  /// Starts the io thread and waits (up to 10 s) until the first connection is identified or
  /// has failed; either way the thread goes on (reconnecting) and states report the outcome.
  void start(StateCallback on_state) override;
  void stop() override;
  void push(const std::vector<Setpoint>& setpoints) override;
  void hold() override;
  std::size_t queued() const override;
  model::ServoDegrees last_commanded() const override;
  BackendState latest() const override;
  /// The job on a twin copy of the cell (cell_twin.hpp); nothing when preflight is off. Any
  /// thread.
  std::optional<std::vector<BackendState>> dry_run(const DryRunRequest& request) const override;
  /// Link silence and noise, and clear, on the emulator (its control socket); with the twin
  /// behind it (has_twin()) also a servo stall and an object slip, which the harness applies to
  /// its twin between two frames (the measured joint then lags its command; the object's grasp
  /// comes back on the side channel). None on a board. inject_fault() checks the servo index,
  /// the object (the emulator's scene) and the friction (0..1) itself; any thread.
  std::vector<FaultInjection::Kind> injectable_faults() const override;
  std::optional<std::string> inject_fault(const FaultInjection& fault) override;

  static constexpr double kServoFrameS = SetpointStreamer::kFrameS;

 private:
  bool has_twin() const;

  const model::ArmModel& model_;
  MegaBackendConfig config_;
  std::vector<SceneObject> scene_objects_;  // the emulator's scene, if it has one
  std::unique_ptr<const CellTwin> cell_;    // the preflight's cell, when it is on
  std::unique_ptr<ShadowTwin> shadow_;      // when on and no physics is behind the firmware
  std::unique_ptr<LinkShared> shared_;      // pending setpoints, the latest state: both threads'
  std::unique_ptr<MegaLink> link_;          // the io thread's
  std::thread thread_;
};

}  // namespace braccio::gateway
