#pragma once
// Backend: what executes timed joint setpoints and reports the arm. It plans nothing.
//
// Input: setpoints, one per servo frame (Backend::frame_s(), 20 ms), M1..M6 in servo degrees,
// each with a sequence number. They are queued ahead of time (a whole job's motion may be
// queued at once): the backend plays one per frame, in order, from the frame after it gets
// them, and holds the last one when the queue runs dry. hold() drops whatever is queued and
// holds the arm where it is commanded now.
//
// Output: one BackendState per servo frame, through the callback given to start(), called on
// the backend's own thread (the receiver must hand it off quickly). Measured joints only where
// the arm can measure them (the twin can; the Braccio's servos report nothing).
//
// Thread safety: push(), hold() and queued() may be called from any thread.

#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "braccio/model/arm_model.hpp"

namespace braccio::gateway {

struct Setpoint {
  std::uint64_t seq = 0;            // increasing; reported back as it is executed
  model::ServoDegrees servo_deg{};  // M1..M6
};

enum class ObjectGrasp { kUnknown, kFree, kTouched, kHeld, kSlipping, kDropped };

struct ObjectReport {
  std::string name;
  Eigen::Isometry3d X_WO = Eigen::Isometry3d::Identity();  // metres, world
  ObjectGrasp grasp = ObjectGrasp::kUnknown;
};

struct BackendState {
  double time_s = 0.0;  // the backend's clock (sim time on the twin)
  std::int64_t frame = 0;
  model::ServoDegrees commanded{};  // latched this frame
  std::optional<model::ServoDegrees> measured;
  std::uint64_t executed_seq = 0;  // last setpoint played (0: none yet)
  std::size_t queued = 0;          // setpoints still queued after this frame
  double gripper_opening_m = 0.0;  // between the pads (measured, or from the command)
  Eigen::Isometry3d X_WG = Eigen::Isometry3d::Identity();  // gripper centre
  std::vector<ObjectReport> objects;
  bool healthy = true;
  std::string fault;    // what went wrong, for a person
  std::string refusal;  // the last setpoint refused this frame, if any
};

struct BackendCapabilities {
  bool measured_joints = false;
  bool object_poses = false;
  bool grasp_state = false;
  bool gripper_pose = false;
};

class Backend {
 public:
  using StateCallback = std::function<void(const BackendState&)>;

  virtual ~Backend() = default;

  virtual std::string kind() const = 0;  // "twin" or "mega"
  virtual std::string description() const = 0;
  virtual BackendCapabilities capabilities() const = 0;
  virtual std::vector<std::string> object_names() const { return {}; }
  virtual double frame_s() const { return 0.02; }

  /// Starts the backend's thread; `on_state` gets every frame's state until stop().
  virtual void start(StateCallback on_state) = 0;
  /// Stops the thread (holding the arm) and returns once it has ended. Idempotent.
  virtual void stop() = 0;

  /// Appends setpoints to the queue.
  virtual void push(const std::vector<Setpoint>& setpoints) = 0;
  /// Drops the queue; the arm holds its present command.
  virtual void hold() = 0;
  virtual std::size_t queued() const = 0;
  /// The setpoint the arm was last commanded to (played, not merely queued); where a new
  /// motion must start after hold() or once the queue has run dry.
  virtual model::ServoDegrees last_commanded() const = 0;
  /// The state of the last frame (before start(): the initial state).
  virtual BackendState latest() const = 0;
};

}  // namespace braccio::gateway
