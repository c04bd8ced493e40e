#pragma once
// A scripted pick and place for the twin's demo, tests and benchmark: a timed joint sequence,
// one setpoint per servo frame (50 Hz), computed with the model's IK (top_down strategy), the
// way the gateway's planner will feed a backend. It plans nothing clever: fixed phases, straight
// vertical lines for the gripper near the objects, joint-space moves elsewhere, and the carry
// as a single step command so that the base turns at its servo's full rated speed.
//
// Per task:  approach (joint move above the object, gripper open)  descend  close  lift
//            carry (one step command)  lower  release  retreat
// Positions are the gripper centre's, world frame, metres.

#include <string>
#include <vector>

#include "braccio/common/expected.hpp"
#include "braccio/model/arm_model.hpp"
#include "braccio/sim/scene.hpp"

namespace braccio::sim {

struct PickPlaceTask {
  std::string object;                                 // for the phase names
  Eigen::Vector3d p_pick = Eigen::Vector3d::Zero();   // gripper centre when grasping
  Eigen::Vector3d p_place = Eigen::Vector3d::Zero();  // gripper centre when releasing
  double grasp_width_m = 0.0;                         // the object's width across the fingers
  /// Turn the wrist so that the fingers close across the object's faces (a box): the object's
  /// yaw (rad). Empty: wrist roll 0 (a ball).
  std::optional<double> align_yaw;
};

/// A task for a scene object: grasped at its centre (raised by `grasp_raise_m`, which keeps the
/// fingertips off the table), put down with its centre over `place_xy` at the same height.
PickPlaceTask task_for(const ObjectSpec& object, const Eigen::Vector2d& place_xy,
                       double grasp_raise_m = 0.0);

/// The demo's and the benchmark's tasks: every object of the scene, in order, put down a
/// quarter turn of the base away at the same reach (spheres turning clockwise, boxes
/// anticlockwise: from the default scene's places that keeps the base within its range). Boxes
/// are grasped 5 mm above their centre: where the hand must tilt, the fingertips then clear the
/// floor guard.
std::vector<PickPlaceTask> quarter_turn_tasks(const Scene& scene);
/// Where quarter_turn_tasks puts `object` down (its centre, x and y).
Eigen::Vector2d quarter_turn_target(const ObjectSpec& object);

struct ScriptOptions {
  double approach_height_m = 0.06;  // above the grasp, for approach and retreat
  double lift_height_m = 0.08;
  double linear_speed_m_s = 0.05;     // descend, lift, lower, retreat
  double joint_speed_fraction = 0.5;  // of each servo's rated speed, for the approach
  double open_clearance_m = 0.012;    // each pad this far from the object when open
  double close_s = 0.5;               // squeeze before lifting
  double carry_settle_s = 0.4;        // after the base turn has had time to finish
  double release_s = 0.4;
  double place_drop_m = 0.0005;  // release this far above the grasp height
  double settle_s = 0.5;         // at the end of the script
};

struct ScriptPhase {
  std::string name;  // "ball: lift"
  int first_frame = 0;
};

struct Script {
  std::vector<model::JointPositions> setpoints;  // one per servo frame, from frame 0
  std::vector<ScriptPhase> phases;               // in order
  double frame_s = 0.02;
  /// The phase a frame belongs to.
  const ScriptPhase& phase_at(int frame) const;
  double duration_s() const { return static_cast<double>(setpoints.size()) * frame_s; }
};

/// The script for the tasks in order, starting from `start`. Fails naming the phase and the
/// IK's reason if a pose is unreachable or under the floor guard.
Expected<Script, std::string> plan_pick_place(const model::ArmModel& model,
                                              const std::vector<PickPlaceTask>& tasks,
                                              const model::JointPositions& start,
                                              const ScriptOptions& options = {},
                                              double frame_s = 0.02);

}  // namespace braccio::sim
