#pragma once
// TwinWorld: the Braccio in Bullet. The arm is a btMultiBody built from the ArmModel (every
// joint, shape and mass from the URDF, fixed base at the world origin); the table and the
// scene's objects are rigid bodies. Objects are held only by contact friction: nothing ever
// attaches an object to the gripper.
//
// Servos. Every actuated joint has a servo that follows its commanded position the way the
// Braccio's do: no faster than the joint's rated speed (URDF velocity), with no more than its
// stall torque or force (URDF effort), holding position under load within that torque. The two
// fingers are geared to each other; each has its servo, so the gripper closing on an object
// stops at contact and squeezes it with the servo's force on each pad.
//
// Time. The physics steps at a fixed rate (the scene's step_s, 1 kHz by default). Commands are
// latched at the start of each servo frame (20 ms) and the state is reported at the end of it.
// The same commands give bit-identical states on the same build. The clock runs as fast as the
// CPU allows unless pacing is set, then it is held to the wall clock (scaled by `speed`).
//
// Commands are checked before they reach the physics: not finite, outside a joint's limits, or
// below the floor guard (model::check_floor) is refused with a message and changes nothing.
//
// Faults. A non-finite or blown-up body (speed, position or joint rate beyond any the arm can
// reach) stops the physics where it is: the clock goes on, the state keeps the last sound
// values, health says what happened, and every later command is refused.
//
// Not thread-safe: one thread owns a TwinWorld. The ArmModel must outlive it (it is kept by
// reference); the Scene is copied.

#include <functional>
#include <memory>
#include <string>
#include <string_view>

#include "braccio/common/expected.hpp"
#include "braccio/model/arm_model.hpp"
#include "braccio/sim/scene.hpp"
#include "braccio/sim/sim_error.hpp"
#include "braccio/sim/twin_state.hpp"

namespace braccio::sim {

struct CommandRefusal {
  enum class Reason { kNonFinite, kJointLimit, kBelowFloor, kFaulted, kUnknownObject, kOutOfRange };
  Reason reason = Reason::kNonFinite;
  std::string message;
};
const char* to_string(CommandRefusal::Reason reason);

enum class Pacing {
  kAsFastAsPossible,
  kWallClock,  // one simulated second per 1/speed wall-clock seconds
};

class TwinWorld {
 public:
  /// Builds the world with the arm at `initial` (default: home, gripper closed), at rest,
  /// commanded to stay there. Throws SimError if the model or scene cannot be simulated, and
  /// refuses (SimError) an initial pose that fails the command checks.
  TwinWorld(const model::ArmModel& model, const Scene& scene);
  TwinWorld(const model::ArmModel& model, const Scene& scene, const model::JointPositions& initial);
  ~TwinWorld();
  TwinWorld(const TwinWorld&) = delete;
  TwinWorld& operator=(const TwinWorld&) = delete;

  /// Joint positions M1..M6 (rad, and m for the gripper finger) for the servos to follow from
  /// the next servo frame on. Returns the sim time at which it takes effect, or why it is
  /// refused (nothing changes then).
  Expected<double, CommandRefusal> command(const model::JointPositions& q);
  /// The same in servo degrees M1..M6, through the URDF's calibration.
  Expected<double, CommandRefusal> command_servo(const model::ServoDegrees& servo_deg);

  /// Steps one servo frame (steps_per_frame physics steps) and returns the state at its end.
  const TwinState& advance_frame();
  /// Advances whole frames until at least `seconds` of sim time have passed, calling on_frame
  /// (if given) after each.
  void run_for(double seconds, const std::function<void(const TwinState&)>& on_frame = {});

  /// The state at the end of the last frame (at construction: the initial state).
  const TwinState& state() const;
  double sim_time_s() const;

  void set_pacing(Pacing pacing, double speed = 1.0);

  /// The servos' supply from the next step on, as a share of full power (0..1, clamped): each
  /// servo's torque scales with it, so 0 leaves the arm limp under gravity (the shield's pin 12
  /// low) and a soft start's duty cycle gives a weak arm. The commands are kept meanwhile.
  void set_servo_power(double fraction);
  double servo_power() const;

  /// A disturbance for tests and demos: an impulse (N s) on an object's centre, applied at the
  /// next step. Refuses an unknown object or a non-finite impulse.
  Expected<double, CommandRefusal> apply_object_impulse(std::string_view object,
                                                        const Eigen::Vector3d& impulse_Ns);

  /// Faults on demand (InjectFault, for testing clients), in place from the next step on and
  /// until clear_faults():
  /// - stall_servo(i): servo i (0..5, M1..M6; the gripper's with its mirror finger) stops where
  ///   its joint is now and stays there, whatever it is commanded. Commands still latch
  ///   (state().commanded follows them), so the measured joint lags the commanded one as a
  ///   stalled or blocked servo's would. Refuses an index outside 0..5.
  /// - set_object_friction(name, mu): the object's friction coefficient (0..1) for the contacts
  ///   it makes from now on and for those it has now. Bullet combines the two bodies' frictions
  ///   (their product, btManifoldResult::calculateCombinedFriction) when a contact point is
  ///   made, and an anchored point keeps its own: so the points in place are updated too, and a
  ///   held object slips at once where the pads' squeeze no longer holds its weight. Refuses an
  ///   unknown object or a coefficient outside 0..1.
  /// clear_faults() frees every stalled servo (each follows its present command again) and
  /// gives every object its scene's friction back.
  Expected<double, CommandRefusal> stall_servo(int index);
  Expected<double, CommandRefusal> set_object_friction(std::string_view object, double friction);
  void clear_faults();
  /// Whether servo i (0..5) is stalled.
  bool servo_stalled(int index) const;

  const model::ArmModel& model() const;
  const Scene& scene() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace braccio::sim
