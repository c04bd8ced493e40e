#pragma once
// A plan: timed joint setpoints, one per servo frame, M1..M6 in servo degrees, with its phases,
// the grasp checks a pick/place asks of the job engine, and warnings for the job's record. Or,
// when no plan can be made, the reason.

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include "braccio/model/arm_model.hpp"

namespace braccio::gateway {

/// Why a request cannot be planned (the api maps each to one ErrorCode).
enum class PlanFailure {
  kInvalidArgument,   // a value outside what the request allows
  kOutsideWorkspace,  // a point outside the arm's workspace
  kBelowFloor,        // a pose would put the arm into the table (or its margin)
  kUnreachable,       // inside the workspace, but no pose within the joint limits
  kLimitExceeded,     // a timed path faster than the servos can follow
  kArmState,          // the arm's present command is out of range (a backend fault)
  kTimedOut,          // planning took longer than its time limit
  kAbandoned,         // planning stopped because nobody wants the plan any more
};

struct PlanError {
  PlanFailure failure = PlanFailure::kInvalidArgument;
  std::string message;  // for a person: what is wrong and what is allowed
  std::string field;    // the API field path at fault ("pick_place.pick"), or ""
};

struct PlanPhase {
  std::string name;
  int first_frame = 0;  // servo frame index
};

/// Pick/place: an object held from `lift_from` (the start of the lift) on must stay held until
/// `held_until` (the start of the opening), and one must be held from `held_from` (the end of
/// the lift); servo frame indices into Plan::frames.
struct GraspCheck {
  int lift_from = 0;
  int held_from = 0;
  int held_until = 0;
  Eigen::Vector3d p_pick_m = Eigen::Vector3d::Zero();
  std::string object_hint;  // "ball", "box" or "" (any)
};

struct Plan {
  std::vector<model::ServoDegrees> frames;  // servo frame k plays k * servo_frame_s after start
  std::vector<PlanPhase> phases;            // in order; phases[0].first_frame == 0
  std::optional<GraspCheck> grasp;
  std::vector<std::string> warnings;  // for Job.warnings
  model::ServoDegrees end{};          // the last frame (or the start, if no motion)
  double servo_frame_s = 0.0;         // the backend's servo frame period
  double duration_s() const { return static_cast<double>(frames.size()) * servo_frame_s; }
  /// The index of the phase servo frame `frame` belongs to.
  int phase_at(int frame) const;
};

}  // namespace braccio::gateway
