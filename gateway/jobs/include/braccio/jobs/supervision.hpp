#pragma once
// Supervision of a running job by what the backend can measure, keyed on its capabilities:
// - perception: the yaw of the object near a pick point (object poses), for a box's grasp;
// - the grasp: from the end of the lift to the release an object must be held, and one held
//   from the start of the lift on must stay held (grasp state): a drop during the lift is
//   OBJECT_DROPPED, not "nothing grasped";
// - tracking: a measured joint (M1..M5) that stays more than kTrackingErrorDeg from its
//   command for kTrackingTimeS fails the job BACKEND_FAULT naming it (a stalled or blocked
//   servo); the gripper is left out, as it stops at the object it closes on;
// - arrival: a job ends once the arm has reached its last setpoint (measured joints), or as
//   soon as the last setpoint is played where the joints cannot be measured;
// - placement: where a pick/place's object ended, against its place point (object poses,
//   measured or predicted).
// A backend that cannot measure something is never failed for it.

#include <array>
#include <optional>
#include <string>

#include "braccio/api.hpp"
#include "braccio/backends/backend.hpp"
#include "braccio/planning/motion_request.hpp"
#include "braccio/planning/plan.hpp"

namespace braccio::gateway {

struct JobFailure {
  v1::ErrorCode code = v1::ERROR_CODE_UNSPECIFIED;
  std::string message;
};

/// Where a pick/place's object ended (measured or predicted, as the backend reports it).
struct Placement {
  std::string object;
  Eigen::Vector3d p_WO = Eigen::Vector3d::Zero();  // its centre, metres
  double error_m = 0.0;                            // from the place point, in the table's plane
  bool predicted = false;
};

class Supervisor {
 public:
  /// What one running job has seen so far.
  struct Watch {
    std::string held_object;  // the object held since the lift
    int settle_frames = 0;    // servo frames since the last setpoint was played
    // Per joint M1..M5: the backend time since which it has been off its command (< 0: on it).
    std::array<double, model::kArmJointCount> off_since_s{-1.0, -1.0, -1.0, -1.0, -1.0};
  };

  // The twin's servos lag a planned motion by 6.0 servo degrees at worst (M4 in a full-speed
  // joint move, above 5 degrees for 0.4 s: fault_injection_test's
  // TheTwinsNormalTrackingErrorStaysInsideTheStallCheck prints it). Past 10 degrees for 0.3 s
  // the servo is not moving with its command: stalled, or blocked by something in its way.
  static constexpr double kTrackingErrorDeg = 10.0;
  static constexpr double kTrackingTimeS = 0.3;

  explicit Supervisor(BackendCapabilities caps) : caps_(caps) {}
  const BackendCapabilities& capabilities() const { return caps_; }

  /// The yaw of the object within 40 mm of a pick/place's pick point, if the backend reports
  /// object poses; nothing for any other request.
  std::optional<double> object_yaw_near(const MotionRequest& request,
                                        const BackendState& state) const;

  /// The grasp check at servo frame `index` of `plan`: a failure, or nothing if all is well
  /// (or the backend cannot tell).
  std::optional<JobFailure> check_grasp(const Plan& plan, int index, const BackendState& state,
                                        Watch& watch) const;

  /// The tracking check for one servo frame of a running job (measured joints only): a failure
  /// once a joint has been off its command by more than kTrackingErrorDeg for kTrackingTimeS.
  std::optional<JobFailure> check_tracking(const BackendState& state, Watch& watch) const;

  /// After the last setpoint has been played: true once the arm has arrived (within 1 servo
  /// degree on M1..M5, or after half a second of settling at most), at once where the joints
  /// cannot be measured.
  bool arrived(const BackendState& state, Watch& watch) const;

  /// A pick/place's placed object at the end: the one held since the lift where grasps are
  /// seen, else the one nearest the place point; nothing for another request or a backend that
  /// reports no objects.
  std::optional<Placement> placement(const MotionRequest& request, const BackendState& state,
                                     const Watch& watch) const;

 private:
  BackendCapabilities caps_;
};

}  // namespace braccio::gateway
