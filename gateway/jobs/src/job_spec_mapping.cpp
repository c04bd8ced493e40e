#include "braccio/jobs/job_spec_mapping.hpp"

#include <cmath>
#include <limits>
#include <string>

#include "braccio/api/error.hpp"
#include "braccio/api/protocol.hpp"
#include "braccio/model/units.hpp"

namespace braccio::gateway {
namespace {

Unexpected<v1::Error> invalid(std::string message, std::string field) {
  return unexpected(make_error(v1::INVALID_ARGUMENT, std::move(message), std::move(field)));
}

Expected<Eigen::Vector3d, v1::Error> point_m(const v1::PointMm& p, bool present,
                                             const std::string& field) {
  if (!present) return invalid(field + " is missing: give x_mm, y_mm and z_mm", field);
  const double v[3] = {p.x_mm(), p.y_mm(), p.z_mm()};
  const char* names[3] = {".x_mm", ".y_mm", ".z_mm"};
  for (int i = 0; i < 3; ++i) {
    if (!std::isfinite(v[i])) {
      return invalid(field + names[i] + " is " + (std::isnan(v[i]) ? "NaN" : "infinite") +
                         ": give a finite position in millimetres",
                     field + names[i]);
    }
  }
  return Eigen::Vector3d(Eigen::Vector3d(v[0], v[1], v[2]) * 1e-3);
}

template <class Repeated>
Expected<model::ServoDegrees, v1::Error> servo_degrees(const Repeated& values,
                                                       const std::string& what,
                                                       const std::string& field) {
  if (values.size() != model::kJointCount) {
    return invalid(what + ": expected 6 servo angles M1..M6, got " + std::to_string(values.size()),
                   field);
  }
  model::ServoDegrees s{};
  for (int i = 0; i < model::kJointCount; ++i) s[i] = values.Get(i);
  return s;
}

Expected<MotionRequest, v1::Error> pick_place(const v1::PickPlace& m) {
  PickPlaceRequest r;
  auto pick = point_m(m.pick(), m.has_pick(), "pick_place.pick");
  if (!pick) return unexpected(pick.error());
  auto place = point_m(m.place(), m.has_place(), "pick_place.place");
  if (!place) return unexpected(place.error());
  r.p_pick_m = *pick;
  r.p_place_m = *place;
  if (!v1::ObjectKind_IsValid(m.object())) {
    return invalid("pick_place.object = " + std::to_string(m.object()) +
                       " is not an ObjectKind: give OBJECT_KIND_BALL, OBJECT_KIND_BOX, or leave "
                       "it unset for any object",
                   "pick_place.object");
  }
  r.object = to_object_kind(m.object());
  if (m.has_object_yaw_deg()) r.object_yaw_rad = model::deg_to_rad(m.object_yaw_deg());
  r.approach_height_m = model::mm_to_m(m.approach_height_mm());
  r.grip_servo_deg = m.grip_servo_deg();
  r.open_width_m = model::mm_to_m(m.open_width_mm());
  r.speed_fraction = m.speed_fraction();
  return MotionRequest(r);
}

Expected<MotionRequest, v1::Error> trajectory(const v1::Trajectory& m) {
  TrajectoryRequest r;
  for (int w = 0; w < m.waypoints_size(); ++w) {
    auto p = point_m(m.waypoints(w), true, "trajectory.waypoints[" + std::to_string(w) + "]");
    if (!p) return unexpected(p.error());
    r.waypoints_m.push_back(*p);
  }
  for (int w = 0; w < m.joint_waypoints_size(); ++w) {
    const v1::JointWaypoint& jw = m.joint_waypoints(w);
    const std::string field = "trajectory.joint_waypoints[" + std::to_string(w) + "]";
    auto s = servo_degrees(jw.servo_deg(), field + ".servo_deg", field);
    if (!s) return unexpected(s.error());
    r.joint_waypoints.push_back({jw.time_s(), *s});
  }
  switch (m.interpolation()) {
    case v1::INTERPOLATION_UNSPECIFIED:
    case v1::INTERPOLATION_CUBIC_SPLINE:
      r.interpolation = Interpolation::kCubicSpline;
      break;
    case v1::INTERPOLATION_LINEAR:
      r.interpolation = Interpolation::kLinear;
      break;
    case v1::INTERPOLATION_SHAPE_PRESERVING:
      r.interpolation = Interpolation::kShapePreserving;
      break;
    default:
      return invalid("trajectory.interpolation = " + std::to_string(m.interpolation()) +
                         " is not an Interpolation: give INTERPOLATION_CUBIC_SPLINE, "
                         "INTERPOLATION_LINEAR or INTERPOLATION_SHAPE_PRESERVING",
                     "trajectory.interpolation");
  }
  if (r.interpolation != Interpolation::kCubicSpline && m.joint_waypoints_size() == 0)
    return invalid("trajectory.interpolation: " + v1::Interpolation_Name(m.interpolation()) +
                       " is for joint_waypoints; Cartesian waypoints follow cscvn's spline",
                   "trajectory.interpolation");
  r.sample_step_m = model::mm_to_m(m.sample_step_mm());
  r.max_speed_m_s = model::mm_to_m(m.max_speed_mm_s());
  // A speed too small for a double in m/s is still a speed, not 0 ("no cap"): the planner
  // refuses it as below its minimum.
  if (r.max_speed_m_s == 0.0 && m.max_speed_mm_s() > 0.0)
    r.max_speed_m_s = std::numeric_limits<double>::denorm_min();
  r.wrist_roll_rad = model::deg_to_rad(m.wrist_roll_deg());
  r.gripper_servo_deg = m.gripper_servo_deg();
  r.speed_fraction = m.speed_fraction();
  return MotionRequest(std::move(r));
}

}  // namespace

ObjectKind to_object_kind(v1::ObjectKind kind) {
  switch (kind) {
    case v1::OBJECT_KIND_BALL:
      return ObjectKind::kBall;
    case v1::OBJECT_KIND_BOX:
      return ObjectKind::kBox;
    default:
      break;
  }
  return ObjectKind::kUnknown;
}

v1::GraspState to_proto(GraspState grasp) {
  switch (grasp) {
    case GraspState::kFree:
      return v1::GRASP_STATE_FREE;
    case GraspState::kTouched:
      return v1::GRASP_STATE_TOUCHED;
    case GraspState::kHeld:
      return v1::GRASP_STATE_HELD;
    case GraspState::kSlipping:
      return v1::GRASP_STATE_SLIPPING;
    case GraspState::kDropped:
      return v1::GRASP_STATE_DROPPED;
    case GraspState::kUnknown:
      break;
  }
  return v1::GRASP_STATE_UNSPECIFIED;
}

Expected<MotionRequest, v1::Error> to_motion_request(const v1::JobSpec& spec) {
  if (spec.label().size() > kMaxLabelBytes) {
    return invalid("label is " + std::to_string(spec.label().size()) + " bytes: give at most " +
                       std::to_string(kMaxLabelBytes),
                   "label");
  }
  switch (spec.kind_case()) {
    case v1::JobSpec::kPickPlace:
      return pick_place(spec.pick_place());
    case v1::JobSpec::kTrajectory:
      return trajectory(spec.trajectory());
    case v1::JobSpec::kJointMove: {
      auto s = servo_degrees(spec.joint_move().servo_deg(), "joint_move.servo_deg",
                             "joint_move.servo_deg");
      if (!s) return unexpected(s.error());
      return MotionRequest(JointMoveRequest{*s, spec.joint_move().speed_fraction()});
    }
    case v1::JobSpec::kHome:
      return MotionRequest(HomeRequest{spec.home().speed_fraction()});
    case v1::JobSpec::kGripper:
      return MotionRequest(GripperRequest{model::mm_to_m(spec.gripper().opening_mm()),
                                          spec.gripper().speed_fraction()});
    case v1::JobSpec::KIND_NOT_SET:
      break;
  }
  return invalid(
      "the job has no kind: set one of pick_place, trajectory, joint_move, home, gripper", "spec");
}

v1::ErrorCode to_error_code(PlanFailure failure) {
  switch (failure) {
    case PlanFailure::kInvalidArgument:
      return v1::INVALID_ARGUMENT;
    case PlanFailure::kOutsideWorkspace:
      return v1::OUTSIDE_WORKSPACE;
    case PlanFailure::kBelowFloor:
      return v1::BELOW_FLOOR;
    case PlanFailure::kUnreachable:
      return v1::UNREACHABLE;
    case PlanFailure::kLimitExceeded:
      return v1::LIMIT_EXCEEDED;
    case PlanFailure::kArmState:
      return v1::BACKEND_FAULT;
    case PlanFailure::kTimedOut:
      return v1::LIMIT_EXCEEDED;
    case PlanFailure::kAbandoned:  // never reported: nobody is waiting for the plan
      return v1::INTERNAL;
  }
  return v1::ERROR_CODE_UNSPECIFIED;
}

v1::Error to_error(const PlanError& e) {
  return make_error(to_error_code(e.failure), e.message, e.field);
}

}  // namespace braccio::gateway
