#include "braccio/planning/planner.hpp"

#include <cmath>
#include <sstream>
#include <stdexcept>

#include "braccio/model/units.hpp"
#include "plan_support.hpp"

namespace braccio::gateway {

using namespace planning_detail;

const char* to_string(ObjectKind kind) {
  switch (kind) {
    case ObjectKind::kBall:
      return "ball";
    case ObjectKind::kBox:
      return "box";
    case ObjectKind::kUnknown:
      break;
  }
  return "";
}

int Plan::phase_at(int frame) const {
  int i = 0;
  while (i + 1 < static_cast<int>(phases.size()) && phases[i + 1].first_frame <= frame) ++i;
  return i;
}

Planner::Planner(const model::ArmModel& model, Options options)
    : model_(model),
      options_(options),
      timing_(servo_limits(model, options.accel_deg_s2), options.servo_frame_s,
              options.max_job_duration_s) {
  if (!(options.default_speed_fraction >= kMinSpeedFraction) ||
      !(options.default_speed_fraction <= 1.0)) {
    throw std::invalid_argument("planner: the default speed fraction must be in [" +
                                fmt(kMinSpeedFraction, 2) + ", 1]");
  }
}

Expected<double, PlanError> Planner::speed_fraction(double requested,
                                                    const std::string& field) const {
  if (requested == 0.0) return options_.default_speed_fraction;
  if (!std::isfinite(requested) || requested < kMinSpeedFraction || requested > 1.0) {
    std::ostringstream given;
    given << requested;  // as given, however small
    return refuse(PlanFailure::kInvalidArgument,
                  field + " = " + given.str() +
                      " is not a fraction of the servos' rated speed: give " +
                      fmt(kMinSpeedFraction, 2) + ".." + "1, or 0 for the default " +
                      fmt(options_.default_speed_fraction, 2),
                  field);
  }
  return requested;
}

Expected<Plan, PlanError> Planner::plan(const MotionRequest& request, const ServoDegrees& start,
                                        std::optional<double> object_yaw_rad,
                                        const PlanInterrupt& interrupt) const {
  struct Visit {
    const Planner& p;
    const ServoDegrees& start;
    std::optional<double> yaw;
    const PlanInterrupt& interrupt;
    Expected<Plan, PlanError> operator()(const PickPlaceRequest& m) const {
      return p.pick_place(m, start, yaw, interrupt);
    }
    Expected<Plan, PlanError> operator()(const TrajectoryRequest& m) const {
      return p.trajectory(m, start, interrupt);
    }
    Expected<Plan, PlanError> operator()(const JointMoveRequest& m) const {
      return p.joint_move(m, start, interrupt);
    }
    Expected<Plan, PlanError> operator()(const HomeRequest& m) const {
      return p.home(m, start, interrupt);
    }
    Expected<Plan, PlanError> operator()(const GripperRequest& m) const {
      return p.gripper(m, start, interrupt);
    }
  };
  return std::visit(Visit{*this, start, object_yaw_rad, interrupt}, request);
}

Expected<Plan, PlanError> Planner::joint_move(const JointMoveRequest& m, const ServoDegrees& start,
                                              const PlanInterrupt& interrupt) const {
  auto f = speed_fraction(m.speed_fraction, "joint_move.speed_fraction");
  if (!f) return unexpected(f.error());
  const ServoDegrees& target = m.servo_deg;
  auto q = model::servo_to_joints(model_, target);
  if (!q)
    return refuse(PlanFailure::kInvalidArgument, "joint_move.servo_deg: " + q.error(),
                  "joint_move.servo_deg");
  if (auto v = model::check_floor(model_, *q)) {
    return refuse(PlanFailure::kBelowFloor, "joint_move.servo_deg: " + v->message,
                  "joint_move.servo_deg");
  }
  Builder b(start, interrupt);
  b.phase("move");
  b.append(timing_.straight_move(start, target, *f));
  auto plan = b.take(timing_);
  if (!plan) return unexpected(plan.error());
  if (auto ok = check_frames(model_, *plan, "joint_move.servo_deg", interrupt); !ok)
    return unexpected(ok.error());
  return plan;
}

Expected<Plan, PlanError> Planner::home(const HomeRequest& m, const ServoDegrees& start,
                                        const PlanInterrupt& interrupt) const {
  auto f = speed_fraction(m.speed_fraction, "home.speed_fraction");
  if (!f) return unexpected(f.error());
  const ServoDegrees target = model::joints_to_servo(model_, model_.home());
  Builder b(start, interrupt);
  b.phase("home");
  b.append(timing_.straight_move(start, target, *f));
  auto plan = b.take(timing_);
  if (!plan) return unexpected(plan.error());
  if (auto ok = check_frames(model_, *plan, "home", interrupt); !ok) return unexpected(ok.error());
  return plan;
}

Expected<Plan, PlanError> Planner::gripper(const GripperRequest& m, const ServoDegrees& start,
                                           const PlanInterrupt& interrupt) const {
  auto f = speed_fraction(m.speed_fraction, "gripper.speed_fraction");
  if (!f) return unexpected(f.error());
  const model::Joint& g = model_.actuated_joint(model::kGripper);
  const double max_m = 2.0 * g.upper;
  if (!std::isfinite(m.opening_m) || m.opening_m < 0.0 || m.opening_m > max_m + 1e-12) {
    return refuse(PlanFailure::kInvalidArgument,
                  "gripper.opening_mm = " + fmt(model::m_to_mm(m.opening_m)) + " is outside 0..." +
                      fmt(model::m_to_mm(max_m), 0) + " mm (between the pads, 0 closed)",
                  "gripper.opening_mm");
  }
  ServoDegrees target = start;
  target[model::kGripper] = g.servo->to_servo(m.opening_m / 2.0);
  Builder b(start, interrupt);
  b.phase(m.opening_m > 0.0 ? "open" : "close");
  b.append(timing_.straight_move(start, target, *f));
  return b.take(timing_);
}

}  // namespace braccio::gateway
