#pragma once
// What a job asks the arm to do, in the planner's units: metres, radians, seconds, and servo
// degrees (M1..M6, as Braccio.ServoMovement takes them) where a request names servo angles.
// A value of 0 where the comment says so asks for the default. The api's mapping
// (jobs/job_spec_mapping.hpp) fills these from the wire's JobSpec, checking on the way what
// needs no arm (presence, finiteness, counts); the planner checks the rest.

#include <Eigen/Core>
#include <optional>
#include <variant>
#include <vector>

#include "braccio/model/arm_model.hpp"

namespace braccio::gateway {

/// The Braccio kit's objects (their size tunes the grasp); kUnknown: any.
enum class ObjectKind { kUnknown, kBall, kBox };
const char* to_string(ObjectKind kind);  // "ball", "box", "" (unknown)

struct PickPlaceRequest {
  Eigen::Vector3d p_pick_m = Eigen::Vector3d::Zero();   // the object's centre, world
  Eigen::Vector3d p_place_m = Eigen::Vector3d::Zero();  // where its centre is put down
  ObjectKind object = ObjectKind::kUnknown;
  std::optional<double> object_yaw_rad;  // a box's yaw; unset: measured, if the arm can
  double approach_height_m = 0.0;        // 0: 60 mm
  double grip_servo_deg = 0.0;           // M6 when closed; 0: just inside the object
  double open_width_m = 0.0;             // between the pads before the grasp; 0: from the object
  double speed_fraction = 0.0;           // of each servo's rated speed; 0: the default
};

struct JointWaypoint {
  double time_s = 0.0;
  model::ServoDegrees servo_deg{};
};

/// Exactly one of waypoints_m (a Cartesian path of the gripper centre) and joint_waypoints.
/// How joint waypoints are joined (api.proto's Interpolation says what each does).
enum class Interpolation { kCubicSpline, kLinear, kShapePreserving };

struct TrajectoryRequest {
  std::vector<Eigen::Vector3d> waypoints_m;
  std::vector<JointWaypoint> joint_waypoints;
  Interpolation interpolation = Interpolation::kCubicSpline;  // of joint_waypoints
  double sample_step_m = 0.0;  // IK sample spacing on a Cartesian path; 0: 2 mm
  double max_speed_m_s = 0.0;  // cap on the gripper centre's speed; 0: servo limits only
  double wrist_roll_rad = 0.0;
  double gripper_servo_deg = 0.0;  // M6 during the path; 0: keep
  double speed_fraction = 0.0;
};

struct JointMoveRequest {
  model::ServoDegrees servo_deg{};
  double speed_fraction = 0.0;
};

struct HomeRequest {
  double speed_fraction = 0.0;
};

struct GripperRequest {
  double opening_m = 0.0;  // between the pads, 0 closed
  double speed_fraction = 0.0;
};

using MotionRequest = std::variant<PickPlaceRequest, TrajectoryRequest, JointMoveRequest,
                                   HomeRequest, GripperRequest>;

}  // namespace braccio::gateway
