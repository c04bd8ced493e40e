#pragma once
// The backends room: what executes timed joint setpoints and reports the arm. It plans nothing.
//
// Owns: the Backend contract (this file), the factory that builds the backend the config names
// (backend_factory.hpp), and one folder per backend: twin/ (the Bullet twin), mega/ (the
// Arduino Mega over its serial link). May call: the arm model (braccio::model), the twin
// (braccio::sim), YAML reading, the firmware's link code (braccio::firmware_link), the
// emulator's side-channel records (braccio/harness), the cell's words (cell_types.hpp).
// No protobuf: the server maps BackendState to telemetry.
//
// The contract, for every backend:
// - Servo frames. The backend owns the servo frame period (servo_frame_s(): the twin's scene,
//   the firmware's timer); the planner, the job engine and the API take it from here and write
//   it nowhere else. It plays at most one setpoint per servo frame and reports one
//   BackendState per servo frame.
// - Streaming window. push() appends to the backend's queue; a whole job's motion may be
//   queued at once (the twin takes any length; a backend with a bounded window, such as a
//   serial link's, keeps the rest on the host side and streams it ahead). Setpoints play in
//   order from the frame after they arrive, each reported back by its seq as executed_seq.
// - Queue dry. When the queue runs dry the arm holds the last setpoint played; nothing moves
//   by itself. hold() drops whatever is queued and holds the arm where it is commanded now.
// - Faults. A backend that cannot go on (physics diverged, link silent past its watchdog)
//   holds the arm where it is and reports healthy = false with the fault for a person, from
//   the next state on; a setpoint it refuses (out of range) is named in `refusal` in the
//   state of the frame it was due. Nothing ever drops the arm limp.
// - Threads. The backend runs its own thread from start() to stop(); states reach the
//   callback on that thread, so the receiver must hand them off quickly. push(), hold(),
//   queued(), last_commanded() and latest() may be called from any thread.

#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "braccio/common/cell_types.hpp"
#include "braccio/model/arm_model.hpp"

namespace braccio::gateway {

enum class BackendKind { kTwin, kMega };
const char* to_string(BackendKind kind);  // "twin", "mega"

struct Setpoint {
  std::uint64_t seq = 0;            // increasing; reported back as it is executed
  model::ServoDegrees servo_deg{};  // M1..M6
};

/// What a backend can say about an object in the gripper (kUnknown: it cannot tell): the cell's
/// GraspState (braccio/common/cell_types.hpp), as the twin measures it.
using ObjectGrasp = GraspState;

struct ObjectReport {
  std::string name;
  Eigen::Isometry3d X_WO = Eigen::Isometry3d::Identity();  // metres, world
  ObjectGrasp grasp = ObjectGrasp::kUnknown;
  bool predicted = false;  // from a shadow twin that follows the setpoints, not measured
};

/// A serial link's health (the Mega's); backends without a link report none.
struct LinkHealth {
  bool connected = false;                 // identified and streaming
  double round_trip_s = 0.0;              // the last block's send to acknowledgement (sent once)
  std::uint64_t blocks_sent = 0;          // on this connection
  std::uint64_t retransmitted = 0;        // blocks sent again after a NAK or a timeout
  std::uint64_t naks = 0;                 // NAKs from the firmware
  std::uint64_t host_bad_blocks = 0;      // garbage or CRC errors in what the firmware sent
  std::uint64_t firmware_bad_blocks = 0;  // the same in what the host sent (firmware counters)
  std::uint32_t reconnects = 0;           // links lost since start
  std::uint32_t refused_setpoints = 0;    // the firmware's count since its boot
  std::uint32_t late_setpoints = 0;       // dropped by the firmware: their frame had passed
  std::uint32_t setpoints_ahead = 0;      // queued on the firmware, not yet played
};

struct BackendState {
  double time_s = 0.0;                          // the backend's clock (sim time on the twin)
  std::int64_t servo_frame = 0;                 // servo frames since start
  model::ServoDegrees commanded{};              // latched this servo frame
  std::optional<model::ServoDegrees> measured;  // only where the arm can measure its joints
  std::uint64_t executed_seq = 0;               // last setpoint played (0: none yet)
  std::size_t queued = 0;                       // setpoints still queued after this frame
  double gripper_opening_m = 0.0;               // between the pads (measured, or from the command)
  Eigen::Isometry3d X_WG = Eigen::Isometry3d::Identity();  // gripper centre
  std::vector<ObjectReport> objects;
  bool healthy = true;
  std::string fault;    // what went wrong, for a person
  std::string refusal;  // the last setpoint refused this frame, if any
  std::optional<LinkHealth> link;
};

/// An object the backend's world starts with (the twin's scene), as a client needs it to pick it.
struct SceneObject {
  enum class Shape { kSphere, kBox };
  std::string name;
  Shape shape = Shape::kSphere;
  Eigen::Vector3d size_m = Eigen::Vector3d::Zero();        // full extents; a sphere: its diameter
  Eigen::Isometry3d X_WO = Eigen::Isometry3d::Identity();  // at the start, metres, world
  double pick_z_m = 0.0;  // the gripper centre's height for a pick of it as it rests at X_WO
};

/// A fault put in place on demand (InjectFault), for testing clients; each backend makes the
/// ones it can (injectable_faults()).
struct FaultInjection {
  using Kind = FaultKind;  // braccio/common/cell_types.hpp, as the emulator's control record
  Kind kind = Kind::kClear;
  double duration_s = 0.0;    // link silence; link noise (0: until cleared)
  double corrupt_rate = 0.0;  // link noise, fraction of bytes each way
  double drop_rate = 0.0;     // link noise
  int servo_index = 0;        // servo stall: 0..5 for M1..M6
  std::string object;         // object slip: a scene object's name
  double friction = 0.0;      // object slip: its new friction coefficient, slip_friction_ok()
};

struct BackendCapabilities {
  bool measured_joints = false;
  bool object_poses = false;
  bool grasp_state = false;
  bool gripper_pose = false;
  // Predicted by a shadow twin (ObjectReport::predicted), never also measured.
  bool predicted_object_poses = false;
  bool predicted_grasp_state = false;
  bool preflight = false;  // dry_run() runs jobs on a twin copy of the cell
};

/// A job's dry run (preflight) on a twin copy of the cell, at full speed.
struct DryRunRequest {
  model::ServoDegrees start{};       // the arm's commanded pose when the job would start
  std::vector<Setpoint> setpoints;   // the job's whole motion, one per servo frame
  std::vector<SceneObject> objects;  // put in the copy for this run, besides the cell's own
  int settle_frames = 25;            // frames stepped after the last setpoint
};

class Backend {
 public:
  using StateCallback = std::function<void(const BackendState&)>;

  virtual ~Backend() = default;

  virtual BackendKind kind() const = 0;
  virtual std::string description() const = 0;
  virtual BackendCapabilities capabilities() const = 0;
  virtual std::vector<std::string> object_names() const { return {}; }
  /// The objects the world starts with (none on a real arm: it cannot see any).
  virtual std::vector<SceneObject> scene_objects() const { return {}; }
  /// Backend seconds per wall second while a job moves the arm: 1 on a real arm; on the twin
  /// its pacing (0: as fast as the CPU allows, no fixed ratio).
  virtual double pacing() const { return 1.0; }
  /// The servo frame period, seconds; constant for the backend's life.
  virtual double servo_frame_s() const = 0;

  /// Starts the backend's thread; `on_state` gets every servo frame's state until stop().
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
  /// The state of the last servo frame (before start(): the initial state).
  virtual BackendState latest() const = 0;

  /// Preflight (capabilities().preflight): runs `request` on a fresh twin copy of the cell and
  /// returns its states, one per servo frame (each setpoint played, then the settling frames),
  /// as the live backend would report them; nothing where the backend has no preflight. Any
  /// thread, concurrently with the live arm; moves nothing.
  virtual std::optional<std::vector<BackendState>> dry_run(const DryRunRequest& request) const {
    (void)request;
    return std::nullopt;
  }

  /// The faults inject_fault() can make here (none: InjectFault is refused).
  virtual std::vector<FaultInjection::Kind> injectable_faults() const { return {}; }
  /// Puts `fault` in place (kClear undoes every one); the reason for a person if it cannot, or
  /// nothing once it is in place. Any thread.
  virtual std::optional<std::string> inject_fault(const FaultInjection& fault) {
    (void)fault;
    return std::string("this backend makes no faults on demand");
  }
};

}  // namespace braccio::gateway
