#pragma once
// TwinState: what the twin reports at every servo frame (50 Hz). Units SI; poses are in the
// world frame (table top at z = 0); sim_time_s is the simulation clock, not the wall clock.

#include <Eigen/Geometry>
#include <cstdint>
#include <string>
#include <vector>

#include "braccio/common/cell_types.hpp"  // GraspState
#include "braccio/model/arm_model.hpp"

namespace braccio::sim {

/// The contacts of one object (touching points only: Bullet's speculative ones are not counted).
struct ContactSummary {
  bool left_finger = false;
  bool right_finger = false;
  bool other_arm_link = false;  // any arm link but the finger pads
  bool table = false;
  bool other_object = false;
  int points = 0;
  double penetration_m = 0.0;   // deepest point of this frame (>= 0)
  double finger_force_n = 0.0;  // normal force of the finger contacts, summed over the pads
};

struct ObjectState {
  std::string name;
  Eigen::Isometry3d X_WO = Eigen::Isometry3d::Identity();
  Eigen::Vector3d v_WO = Eigen::Vector3d::Zero();  // linear velocity, m/s
  ContactSummary contacts;
  GraspState grasp = GraspState::kFree;
  /// While held or slipping: how far the object has moved in the gripper frame since it became
  /// held (m). 0 otherwise.
  double slip_m = 0.0;
  /// Deepest penetration into anything since the world was built (m), sampled every step.
  double peak_penetration_m = 0.0;
};

struct Health {
  bool ok = true;
  std::string fault;  // what went wrong, for a person ("ball: position is NaN at t = ...")
  double fault_time_s = 0.0;
};

struct TwinState {
  double sim_time_s = 0.0;
  std::int64_t frame = 0;                                           // servo frames since the start
  model::JointPositions commanded = model::JointPositions::Zero();  // latched servo targets
  model::JointPositions measured = model::JointPositions::Zero();   // from the physics
  model::JointPositions measured_velocity = model::JointPositions::Zero();
  double gripper_opening_m = 0.0;                          // distance between the finger pads
  Eigen::Isometry3d X_WG = Eigen::Isometry3d::Identity();  // gripper centre, from the physics
  std::vector<ObjectState> objects;                        // in the scene's order
  int contact_points = 0;                                  // touching points in the whole world
  Health health;
};

}  // namespace braccio::sim
