#include "braccio/backends/twin/twin_backend.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <optional>

#include "braccio/model/servo_calibration.hpp"
#include "braccio/sim/scene.hpp"
#include "braccio/sim/twin_world.hpp"

namespace braccio::gateway {

TwinBackend::TwinBackend(const model::ArmModel& model, const TwinBackendConfig& config)
    : config_(config),
      scene_(std::make_unique<sim::Scene>(sim::load_scene(config.scene))),
      physical_(model.with_servo_offsets(scene_->arm.servo_offsets_deg)) {
  world_ = std::make_unique<sim::TwinWorld>(physical_, *scene_);
  world_->set_pacing(sim::Pacing::kAsFastAsPossible);
  last_commanded_ = model::joints_to_servo(physical_, world_->state().commanded);
  latest_ = convert();
}

TwinBackend::~TwinBackend() { stop(); }

std::string TwinBackend::description() const {
  return "twin: scene " + config_.scene.string() + ", pacing " +
         (config_.pacing == 0.0 ? std::string("max") : std::to_string(config_.pacing) + "x");
}

BackendCapabilities TwinBackend::capabilities() const {
  return {.measured_joints = true, .object_poses = true, .grasp_state = true, .gripper_pose = true};
}

std::vector<std::string> TwinBackend::object_names() const {
  std::vector<std::string> names;
  for (const sim::ObjectSpec& o : scene_->objects) names.push_back(o.name);
  return names;
}

std::vector<SceneObject> scene_objects_of(const sim::Scene& scene) {
  // A box is grasped 5 mm above its centre (as the twin's own scripted pick and place does): where
  // the hand must tilt, the fingertips then clear the floor guard. A ball at its centre.
  constexpr double kBoxGraspRaiseM = 0.005;
  std::vector<SceneObject> out;
  for (const sim::ObjectSpec& o : scene.objects) {
    SceneObject so;
    so.name = o.name;
    const bool box = o.shape == sim::ObjectSpec::Shape::kBox;
    so.shape = box ? SceneObject::Shape::kBox : SceneObject::Shape::kSphere;
    so.size_m = box ? o.size_m : Eigen::Vector3d::Constant(o.diameter_m);
    so.X_WO = o.X_WO;
    so.pick_z_m = o.X_WO.translation().z() + (box ? kBoxGraspRaiseM : 0.0);
    out.push_back(std::move(so));
  }
  return out;
}

std::vector<SceneObject> TwinBackend::scene_objects() const { return scene_objects_of(*scene_); }

double TwinBackend::servo_frame_s() const { return scene_->physics.servo_frame_s; }

BackendState TwinBackend::convert() const {
  const sim::TwinState& ts = world_->state();
  BackendState s;
  s.time_s = ts.sim_time_s;
  s.servo_frame = ts.frame;
  s.commanded = model::joints_to_servo(physical_, ts.commanded);
  s.measured = model::joints_to_servo(physical_, ts.measured);
  s.gripper_opening_m = ts.gripper_opening_m;
  s.X_WG = ts.X_WG;
  for (const sim::ObjectState& o : ts.objects) s.objects.push_back({o.name, o.X_WO, o.grasp});
  s.healthy = ts.health.ok;
  s.fault = ts.health.fault;
  return s;
}

void TwinBackend::start(StateCallback on_state) {
  if (thread_.joinable()) return;
  on_state_ = std::move(on_state);
  thread_ = std::thread([this] { run(); });
}

void TwinBackend::stop() {
  {
    std::lock_guard lock(mutex_);
    queue_.clear();
    stop_ = true;
  }
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void TwinBackend::push(const std::vector<Setpoint>& setpoints) {
  {
    std::lock_guard lock(mutex_);
    queue_.insert(queue_.end(), setpoints.begin(), setpoints.end());
  }
  wake_.notify_all();
}

void TwinBackend::hold() {
  std::lock_guard lock(mutex_);
  queue_.clear();
}

std::size_t TwinBackend::queued() const {
  std::lock_guard lock(mutex_);
  return queue_.size();
}

model::ServoDegrees TwinBackend::last_commanded() const {
  std::lock_guard lock(mutex_);
  return last_commanded_;
}

BackendState TwinBackend::latest() const {
  std::lock_guard lock(mutex_);
  return latest_;
}

std::vector<FaultInjection::Kind> TwinBackend::injectable_faults() const {
  return {FaultInjection::Kind::kServoStall, FaultInjection::Kind::kObjectSlip,
          FaultInjection::Kind::kClear};
}

std::optional<std::string> TwinBackend::inject_fault(const FaultInjection& fault) {
  switch (fault.kind) {
    case FaultInjection::Kind::kServoStall:
      if (fault.servo_index < 0 || fault.servo_index >= model::kJointCount)
        return "servo index " + std::to_string(fault.servo_index) + " is not one: 0..5 (M1..M6)";
      break;
    case FaultInjection::Kind::kObjectSlip: {
      const bool known =
          std::any_of(scene_->objects.begin(), scene_->objects.end(),
                      [&](const sim::ObjectSpec& o) { return o.name == fault.object; });
      if (!known) return "no object named '" + fault.object + "' in the twin's scene";
      if (!slip_friction_ok(fault.friction))
        return "friction " + std::to_string(fault.friction) + " is outside 0..1";
      break;
    }
    case FaultInjection::Kind::kClear:
      break;
    case FaultInjection::Kind::kLinkSilence:
    case FaultInjection::Kind::kLinkNoise:
      return std::string("the twin has no serial link: a ") + to_string(fault.kind) +
             " needs the Mega backend on its emulator";
  }
  {
    std::lock_guard lock(mutex_);
    faults_.push_back(fault);
  }
  wake_.notify_all();
  return std::nullopt;
}

void TwinBackend::run() {
  using clock = std::chrono::steady_clock;
  const double frame = servo_frame_s();
  auto next = clock::now();
  while (true) {
    std::optional<Setpoint> sp;
    std::vector<FaultInjection> faults;
    {
      std::lock_guard lock(mutex_);
      if (stop_) break;
      if (!queue_.empty()) {
        sp = queue_.front();
        queue_.pop_front();
      }
      faults.swap(faults_);
    }
    for (const FaultInjection& f : faults) {
      // Checked by inject_fault(); the twin refuses only once it has faulted, which it reports.
      if (f.kind == FaultInjection::Kind::kServoStall) {
        if (auto r = world_->stall_servo(f.servo_index); !r)
          spdlog::warn("twin: servo stall not made: {}", r.error().message);
      } else if (f.kind == FaultInjection::Kind::kObjectSlip) {
        if (auto r = world_->set_object_friction(f.object, f.friction); !r)
          spdlog::warn("twin: object slip not made: {}", r.error().message);
      } else if (f.kind == FaultInjection::Kind::kClear) {
        world_->clear_faults();
      }
    }
    std::string refusal;
    if (sp) {
      auto r = world_->command_servo(sp->servo_deg);
      if (r) {
        executed_seq_ = sp->seq;
        std::lock_guard lock(mutex_);
        last_commanded_ = sp->servo_deg;  // played: a refused one never becomes the command
      } else {
        refusal = std::string(sim::to_string(r.error().reason)) + ": " + r.error().message;
      }
    }
    world_->advance_frame();
    BackendState s = convert();
    s.executed_seq = executed_seq_;
    s.refusal = refusal;
    bool busy = false;
    {
      std::lock_guard lock(mutex_);
      s.queued = queue_.size();
      busy = !queue_.empty();
      latest_ = s;
    }
    if (on_state_) on_state_(s);

    const bool fast = busy && config_.pacing == 0.0;
    const double period_s = busy ? frame / (config_.pacing == 0.0 ? 1.0 : config_.pacing) : frame;
    const auto now = clock::now();
    if (fast) {
      next = now;
      continue;
    }
    next += std::chrono::duration_cast<clock::duration>(std::chrono::duration<double>(period_s));
    if (next < now - std::chrono::milliseconds(100)) next = now;  // fell behind: do not race
    std::unique_lock lock(mutex_);
    // An idle twin wakes at once when a job is queued (or the backend stops).
    wake_.wait_until(lock, next, [&] { return stop_ || (!busy && !queue_.empty()); });
    if (!busy && !queue_.empty()) next = clock::now();
  }
  spdlog::debug("twin thread ended at t = {:.3f} s", world_->sim_time_s());
}

}  // namespace braccio::gateway
