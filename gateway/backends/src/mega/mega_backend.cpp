#include "braccio/backends/mega/mega_backend.hpp"

#include <algorithm>

#include "braccio/backends/mega/cell_twin.hpp"
#include "braccio/backends/mega/harness_channel.hpp"
#include "braccio/backends/mega/shadow_twin.hpp"
#include "braccio/backends/twin/twin_backend.hpp"
#include "braccio/common/build_paths.hpp"
#include "braccio/model/servo_calibration.hpp"
#include "braccio/sim/scene.hpp"
#include "mega_link.hpp"

namespace braccio::gateway {

MegaBackend::MegaBackend(const model::ArmModel& model, const MegaBackendConfig& config)
    : model_(model), config_(config), shared_(std::make_unique<LinkShared>()) {
  // The firmware boots at home (servo 90 on M1..M5, the gripper closed).
  shared_->last_commanded = model::joints_to_servo(model_, model_.home());
  shared_->latest.commanded = shared_->last_commanded;
  shared_->latest.healthy = false;
  shared_->latest.fault = "not connected yet";
  if (has_twin()) scene_objects_ = scene_objects_of(sim::load_scene(config_.emulator->scene));
  if (config_.preflight) {
    cell_ = std::make_unique<const CellTwin>(
        model_,
        cell_scene_of(config_.cell_scene,
                      config_.emulator ? config_.emulator->scene : std::filesystem::path(),
                      braccio::build_paths::scene()),
        sim::load_scene(braccio::build_paths::scene()));
  }
  if (config_.shadow && !has_twin()) {
    shadow_ = std::make_unique<ShadowTwin>(
        model_, sim::load_scene(config_.cell_scene.empty() ? braccio::build_paths::scene()
                                                           : config_.cell_scene));
    scene_objects_ = scene_objects_of(shadow_->cell());
  }
}

MegaBackend::~MegaBackend() { stop(); }

std::vector<FaultInjection::Kind> MegaBackend::injectable_faults() const {
  if (!config_.emulator) return {};  // a board's link is real: never faults on demand
  if (has_twin()) {  // the twin behind the emulator stalls servos and lets objects slip
    return {FaultInjection::Kind::kLinkSilence, FaultInjection::Kind::kLinkNoise,
            FaultInjection::Kind::kServoStall, FaultInjection::Kind::kObjectSlip,
            FaultInjection::Kind::kClear};
  }
  return {FaultInjection::Kind::kLinkSilence, FaultInjection::Kind::kLinkNoise,
          FaultInjection::Kind::kClear};
}

std::optional<std::string> MegaBackend::inject_fault(const FaultInjection& fault) {
  if (!config_.emulator)
    return std::string("a board's link is real: faults on demand need backend.mega.emulator");
  HarnessControl control;
  control.kind = fault.kind;  // one enum: the control record carries it as it is
  switch (fault.kind) {
    case FaultInjection::Kind::kLinkSilence:
    case FaultInjection::Kind::kClear:
      break;
    case FaultInjection::Kind::kLinkNoise:
      control.corrupt_rate = fault.corrupt_rate;
      control.drop_rate = fault.drop_rate;
      break;
    case FaultInjection::Kind::kServoStall:
    case FaultInjection::Kind::kObjectSlip:
      if (!has_twin()) {
        return std::string("the emulator without a scene makes link faults only; a ") +
               to_string(fault.kind) +
               " needs the twin backend or the emulator's twin (backend.mega.emulator.scene)";
      }
      if (fault.kind == FaultInjection::Kind::kServoStall) {
        if (fault.servo_index < 0 || fault.servo_index >= model::kJointCount)
          return "servo index " + std::to_string(fault.servo_index) + " is not one: 0..5 (M1..M6)";
        control.servo_index = fault.servo_index;
      } else {
        const bool known =
            std::any_of(scene_objects_.begin(), scene_objects_.end(),
                        [&](const SceneObject& o) { return o.name == fault.object; });
        if (!known) return "no object named '" + fault.object + "' in the emulator's scene";
        if (!slip_friction_ok(fault.friction))
          return "friction " + std::to_string(fault.friction) + " is outside 0..1";
        control.object = fault.object;
        control.friction = fault.friction;
      }
      break;
  }
  control.duration_s = fault.duration_s;
  std::string path;
  {
    std::lock_guard lock(shared_->mutex);
    path = shared_->emulator_control;
  }
  return send_harness_control(path, control);
}

bool MegaBackend::has_twin() const { return config_.emulator && !config_.emulator->scene.empty(); }

BackendCapabilities MegaBackend::capabilities() const {
  // Only the emulator's twin measures: a board's servos report nothing.
  const bool twin = has_twin();
  return {.measured_joints = twin,
          .object_poses = twin,
          .grasp_state = twin,
          .gripper_pose = twin,
          .predicted_object_poses = shadow_ != nullptr,
          .predicted_grasp_state = shadow_ != nullptr,
          .preflight = cell_ != nullptr};
}

std::optional<std::vector<BackendState>> MegaBackend::dry_run(const DryRunRequest& request) const {
  if (!cell_) return std::nullopt;
  return cell_->dry_run(request);
}

std::vector<SceneObject> MegaBackend::scene_objects() const { return scene_objects_; }

std::vector<std::string> MegaBackend::object_names() const {
  std::vector<std::string> names;
  for (const SceneObject& o : scene_objects_) names.push_back(o.name);
  return names;
}

std::string MegaBackend::description() const {
  if (config_.emulator) {
    return "mega: the firmware in simavr (" + config_.emulator->program.filename().string() +
           "), 250000 baud" +
           (has_twin() ? ", the twin's physics behind it (scene " +
                             config_.emulator->scene.filename().string() + ")"
                       : std::string());
  }
  return "mega: " + config_.device + ", 250000 baud";
}

void MegaBackend::start(StateCallback on_state) {
  if (thread_.joinable()) return;
  link_ = std::make_unique<MegaLink>(model_, config_, shadow_.get(), *shared_, std::move(on_state));
  thread_ = std::thread([this] { link_->run(); });
  // Longer than the emulator may take to print its pty, then the banner wait and identify: a
  // gateway that listened before would refuse the first jobs as "connecting" (seen under load).
  link_->wait_first_outcome(MegaLink::kEmulatorStartTimeout + std::chrono::seconds(10));
}

void MegaBackend::stop() {
  if (!thread_.joinable()) return;
  link_->request_stop();
  thread_.join();
  link_.reset();
}

void MegaBackend::push(const std::vector<Setpoint>& setpoints) {
  std::lock_guard lock(shared_->mutex);
  shared_->pending.insert(shared_->pending.end(), setpoints.begin(), setpoints.end());
}

void MegaBackend::hold() {
  std::lock_guard lock(shared_->mutex);
  shared_->pending.clear();
  shared_->in_firmware = 0;
  shared_->hold_requested = true;
}

std::size_t MegaBackend::queued() const {
  std::lock_guard lock(shared_->mutex);
  return shared_->pending.size() + shared_->in_firmware;
}

model::ServoDegrees MegaBackend::last_commanded() const {
  std::lock_guard lock(shared_->mutex);
  return shared_->last_commanded;
}

BackendState MegaBackend::latest() const {
  std::lock_guard lock(shared_->mutex);
  return shared_->latest;
}

}  // namespace braccio::gateway
