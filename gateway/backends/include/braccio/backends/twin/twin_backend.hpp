#pragma once
// TwinBackend: the Backend on the Bullet twin (braccio::sim::TwinWorld), in its own thread.
//
// The thread plays one queued setpoint per servo frame and reports the twin's state after
// each frame. Pacing (TwinBackendConfig::pacing): while setpoints are queued the twin runs at
// `pacing` sim seconds per wall second, or as fast as the CPU allows (pacing 0, "max"); an idle
// twin runs at wall-clock pace so that telemetry goes on at 50 Hz and the CPU stays free. A thin
// adapter: every physical decision is the twin's.
//
// Faults on demand (inject_fault, any thread): a servo stall and an object's friction, checked
// at once and put in place by the twin's thread at the start of its next servo frame, before
// any later setpoint plays (TwinWorld::stall_servo, set_object_friction, clear_faults).

#include <atomic>
#include <condition_variable>
#include <deque>
#include <memory>
#include <mutex>
#include <thread>

#include "braccio/backends/backend.hpp"
#include "braccio/backends/twin/twin_config.hpp"

namespace braccio::sim {
class TwinWorld;
struct Scene;
}  // namespace braccio::sim

namespace braccio::gateway {

/// The objects a scene starts with, as a client needs them to pick them (a box grasped 5 mm
/// above its centre, a ball at its centre): the twin's, and the Mega emulator's twin's.
std::vector<SceneObject> scene_objects_of(const sim::Scene& scene);

class TwinBackend final : public Backend {
 public:
  /// Builds the twin (throws sim::SceneError / sim::SimError / model::ModelError if it cannot).
  /// `model` is the gateway's (with the config's calibration); the twin's own arm is the
  /// URDF's with the scene's arm.servo_offsets_deg, the arm as built, which servo degrees
  /// drive.
  TwinBackend(const model::ArmModel& model, const TwinBackendConfig& config);
  ~TwinBackend() override;

  BackendKind kind() const override { return BackendKind::kTwin; }
  std::string description() const override;
  BackendCapabilities capabilities() const override;
  std::vector<std::string> object_names() const override;
  std::vector<SceneObject> scene_objects() const override;
  double pacing() const override { return config_.pacing; }
  double servo_frame_s() const override;

  void start(StateCallback on_state) override;
  void stop() override;
  void push(const std::vector<Setpoint>& setpoints) override;
  void hold() override;
  std::size_t queued() const override;
  model::ServoDegrees last_commanded() const override;
  BackendState latest() const override;

  std::vector<FaultInjection::Kind> injectable_faults() const override;
  std::optional<std::string> inject_fault(const FaultInjection& fault) override;

 private:
  void run();
  BackendState convert() const;

  TwinBackendConfig config_;
  std::unique_ptr<sim::Scene> scene_;
  const model::ArmModel physical_;  // the arm as built: servo degrees <-> the world's joints
  std::unique_ptr<sim::TwinWorld> world_;
  StateCallback on_state_;

  mutable std::mutex mutex_;
  std::condition_variable wake_;
  std::deque<Setpoint> queue_;
  std::vector<FaultInjection> faults_;  // injected, for the twin's thread to put in place
  model::ServoDegrees last_commanded_{};
  BackendState latest_;
  std::uint64_t executed_seq_ = 0;
  bool stop_ = false;
  std::thread thread_;
};

}  // namespace braccio::gateway
