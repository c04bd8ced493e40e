#pragma once
// The lab report's closed-form inverse kinematics (chapter 4.2.1) for the gripper centre's
// position.
//
// The base angle comes from atan2(y, x); if that is outside the base's range the base turns
// half a turn and the arm reaches behind itself (the lab report's flip: the planar reach becomes
// negative). What is left is a planar three-link problem in the arm's plane: given the
// approach angle phi of the hand, the wrist point is fixed, and the shoulder and elbow follow
// from the law of cosines, in one of two elbow branches. phi is the free parameter; the
// strategy chooses it.
//
// Planar frame and phi (the lab report's convention): x along the base's forward direction (which
// points away from a target behind the base), y up from the shoulder axis; phi is the hand's
// direction from +x towards +y, so phi = -90 deg is the gripper pointing straight down.
//
// Input and output are SI (metres, radians), world frame (table top z = 0). A refused target
// returns the reason and never a pose.

#include <optional>
#include <string>
#include <vector>

#include "braccio/common/expected.hpp"
#include "braccio/model/arm_model.hpp"

namespace braccio::model {

enum class IkStrategy {
  /// phi from -360 to +360 degrees ascending in 1-degree steps, the first phi with a solution
  /// within the limits (the lab report's branch first at each phi). Reproduces the lab report's
  /// table.
  kLabReportSweep,
  /// The gripper as close to pointing straight down as the arm allows; ties (equally close
  /// phi, or both elbow branches) go to the solution nearest the current pose.
  kTopDown,
  /// The hand at the given approach angle (IkRequest::approach_angle), either branch, nearest
  /// the current pose: a held object keeps its attitude from the pick to the place.
  kGivenApproach,
};

/// The two elbow branches of the planar problem. kLabReport is the lab report's: the upper arm
/// turned clockwise from the shoulder-to-wrist line by the triangle's shoulder angle.
enum class ElbowBranch { kLabReport, kMirror };

enum class IkFailureReason {
  kNonFiniteInput,    // NaN or infinity in the request
  kOutsideWorkspace,  // outside the lab report's workspace
  kBeyondReach,       // farther from the shoulder than the stretched arm
  kJointLimit,        // within reach, but no approach keeps every joint within its limits
  kBelowFloor,        // every solution would put a link or the gripper under the floor guard
};

const char* to_string(IkFailureReason reason);

struct IkFailure {
  IkFailureReason reason = IkFailureReason::kJointLimit;
  std::string message;  // what was wrong and what is allowed, in mm and degrees
};

struct IkRequest {
  Eigen::Vector3d p_WG = Eigen::Vector3d::Zero();  // gripper centre target, metres, world
  IkStrategy strategy = IkStrategy::kTopDown;
  double wrist_roll = 0.0;      // rad, the wrist roll joint (aligns the fingers with an object)
  double approach_angle = 0.0;  // rad, phi for kGivenApproach (IkSolution::approach_angle)
  double gripper = 0.0;  // m, finger position carried into the pose (the floor guard sees it)
  /// The arm's present pose: breaks top_down's ties and sets the base angle when the target is
  /// on the base axis. Home (all 0) if empty.
  std::optional<JointPositions> current;
  bool check_workspace = true;  // refuse targets outside the lab report's workspace
  bool check_floor = true;      // refuse poses under the floor guard
};

struct IkSolution {
  JointPositions q = JointPositions::Zero();
  double approach_angle =
      0.0;  // phi, rad, unwrapped as in the lab report (phi = theta2+theta3+theta4)
  ElbowBranch branch = ElbowBranch::kLabReport;
  bool base_flipped = false;  // the arm reaches behind the base
};

using IkResult = Expected<IkSolution, IkFailure>;

IkResult solve_ik(const ArmModel& model, const IkRequest& request);

/// The approach angle nearest straight down at which every request's target can be reached
/// (each with its own base angle and elbow branch, nearest its own current pose), and the
/// solutions there, in order: a held object picked at one target and put down at another keeps
/// its attitude. Fails with the first target that is unreachable on its own, or with
/// kJointLimit if no single angle serves them all. The requests' strategies are ignored.
Expected<std::vector<IkSolution>, IkFailure> solve_ik_common_approach(
    const ArmModel& model, const std::vector<IkRequest>& requests);

/// The planar solution at one approach angle phi (rad) and branch, within the joint limits,
/// or empty. The building block of both strategies; exposed for tests and tools. No
/// workspace or floor check.
std::optional<IkSolution> solve_at_approach_angle(const ArmModel& model,
                                                  const Eigen::Vector3d& p_WG, double phi,
                                                  ElbowBranch branch, double wrist_roll = 0.0,
                                                  double gripper = 0.0);

}  // namespace braccio::model
