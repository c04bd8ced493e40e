#pragma once
// ServoActuator: one hobby servo (SR431 / SR311) driving one joint of the btMultiBody
// (private to braccio_sim).
//
// Before every physics step the servo asks for a speed towards its target: proportional to the
// error within its proportional band (speed = error / tau), never above its rated speed (URDF
// velocity), never more than it can brake from before the target (sqrt(2 a |error|)), and
// changing by at most its acceleration (the braccio:servo element) per second: the motor and
// gear train take time to spin up and down. Bullet's joint motor meets that speed with at most
// the stall torque or force (URDF effort) per step, so the servo holds position against any
// load within its torque and stalls at it: a closing finger stops at an object and squeezes
// with its force. Bullet's motor impulse is per step, so it is derived from the step.

#include <BulletDynamics/Featherstone/btMultiBody.h>
#include <BulletDynamics/Featherstone/btMultiBodyJointMotor.h>

#include "braccio/model/arm_model.hpp"
#include "braccio/sim/scene.hpp"

namespace braccio::sim {

class ServoActuator {
 public:
  /// max_acceleration: the servo's (a mimic joint has none of its own: its master's).
  ServoActuator(btMultiBody& body, int link, const model::Joint& joint, double max_acceleration,
                const PhysicsSettings& physics);

  /// The position to go to (rad or m), already checked against the limits.
  void set_target(double position) { target_ = position; }
  double target() const { return target_; }
  /// A stall: the target becomes where the joint is now and the speed asked for drops to zero
  /// at once (no braking ramp), as a blocked gear train stops the motor.
  void stop_here() {
    target_ = body_.getJointPos(link_);
    demand_ = 0.0;
    motor_.setVelocityTarget(0.0, 1.0);
  }
  /// Before each physics step: sets the motor's speed demand from the joint's position now.
  void update();
  /// The share of the servo's supply (0: unpowered, limp; 1: full): its torque scales with it.
  void set_power(double fraction);
  btMultiBodyJointMotor& motor() { return motor_; }

 private:
  btMultiBody& body_;
  int link_;
  btMultiBodyJointMotor motor_;
  double tau_;        // s, proportional band as a time constant
  double max_speed_;  // rad/s or m/s
  double max_accel_;  // rad/s^2 or m/s^2
  double step_s_;
  double max_impulse_;  // at full power, per step
  double power_ = 1.0;
  double target_ = 0.0;
  double demand_ = 0.0;  // the speed asked for at the last step
};

}  // namespace braccio::sim
