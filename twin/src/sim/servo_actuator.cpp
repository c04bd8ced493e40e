#include "servo_actuator.hpp"

#include <algorithm>
#include <cmath>

#include "braccio/sim/sim_error.hpp"

namespace braccio::sim {

ServoActuator::ServoActuator(btMultiBody& body, int link, const model::Joint& joint,
                             double max_acceleration, const PhysicsSettings& physics)
    : body_(body),
      link_(link),
      motor_(&body, link, 0.0, joint.effort * physics.step_s),
      tau_(physics.servo_time_constant_s),
      max_speed_(joint.velocity),
      max_accel_(max_acceleration),
      step_s_(physics.step_s),
      max_impulse_(joint.effort * physics.step_s) {
  if (!(joint.effort > 0.0) || !(joint.velocity > 0.0) || !(max_accel_ > 0.0)) {
    throw SimError("joint '" + joint.name +
                   "' needs a positive effort and velocity in its limit and a positive servo "
                   "acceleration");
  }
  motor_.setErp(0.0);  // no position term in Bullet: update() turns the error into a speed
  motor_.setVelocityTarget(0.0, 1.0);
  target_ = body.getJointPos(link);
}

void ServoActuator::set_power(double fraction) {
  power_ = std::clamp(fraction, 0.0, 1.0);
  motor_.setMaxAppliedImpulse(max_impulse_ * power_);
}

void ServoActuator::update() {
  if (power_ == 0.0) {
    // Limp: the motor pushes nothing; once powered again it spins up from the joint's speed.
    demand_ = body_.getJointVel(link_);
    return;
  }
  const double error = target_ - body_.getJointPos(link_);
  const double magnitude = std::abs(error);
  const double speed =
      std::min({magnitude / tau_, max_speed_, std::sqrt(2.0 * max_accel_ * magnitude)});
  const double change = max_accel_ * step_s_;
  demand_ = std::clamp(std::copysign(speed, error), demand_ - change, demand_ + change);
  motor_.setVelocityTarget(demand_, 1.0);
}

}  // namespace braccio::sim
