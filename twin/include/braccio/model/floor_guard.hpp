#pragma once
// The floor guard: the lab report's rescue model (refuse a pose whose gripper centre is too low),
// extended to the whole arm: every collision shape of every link that does not rest on the
// table, and the gripper centre, must stay above table_z + margin.

#include <optional>
#include <string>
#include <vector>

#include "braccio/model/arm_model.hpp"

namespace braccio::model {

struct FloorViolation {
  int link = -1;           // the link whose shape (or the gripper centre) is lowest
  double lowest_z = 0.0;   // metres, world
  double allowed_z = 0.0;  // table_z + margin
  std::vector<int> links;  // every link under the allowed height, lowest first
  std::string message;     // "wrist would reach z = -32.9 mm (also forearm); ..."
};

/// Lowest world z of a shape placed at X_WS.
double lowest_point_z(const Shape& shape, const Eigen::Isometry3d& X_WS);

/// The worst violation for link poses X_WL (from forward_kinematics), or empty.
std::optional<FloorViolation> check_floor(const ArmModel& model,
                                          const std::vector<Eigen::Isometry3d>& X_WL);
/// The same for joint positions.
std::optional<FloorViolation> check_floor(const ArmModel& model, const JointPositions& q);

}  // namespace braccio::model
