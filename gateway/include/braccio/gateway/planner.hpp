#pragma once
// The planner: jobs turned into timed joint setpoints, one per servo frame (20 ms), M1..M6 in
// servo degrees, within every servo's speed (the URDF's rated velocity, times the job's speed
// fraction) and the configured acceleration limit, starting and ending at rest with a
// continuous velocity. It never moves anything: a plan that cannot be made is refused with
// the error code, the field at fault and what is allowed.
//
// Every motion is checked after it is sampled: the frame-to-frame differences (velocity) and
// their differences (acceleration) are measured on the 50 Hz frames themselves, including the
// rest before the first frame and after the last, and the timing is stretched until they fit.

#include <optional>
#include <string>
#include <vector>

#include "braccio/api.hpp"
#include "braccio/common/expected.hpp"
#include "braccio/model/arm_model.hpp"

namespace braccio::gateway {

struct PlanError {
  v1::ErrorCode code = v1::INVALID_ARGUMENT;
  std::string message;
  std::string field;
};

struct PlanPhase {
  std::string name;
  int first_frame = 0;
};

/// Pick/place: the object must be held from `held_from` (the end of the lift) to
/// `held_until` (the start of the opening), frame indices into Plan::frames.
struct GraspCheck {
  int held_from = 0;
  int held_until = 0;
  Eigen::Vector3d p_pick_m = Eigen::Vector3d::Zero();
  std::string object_hint;  // "ball", "box" or "" (any)
};

struct Plan {
  std::vector<model::ServoDegrees> frames;  // frame k plays at k * frame_s after the start
  std::vector<PlanPhase> phases;            // in order; phases[0].first_frame == 0
  std::optional<GraspCheck> grasp;
  std::vector<std::string> warnings;  // for Job.warnings
  model::ServoDegrees end{};          // the last frame (or the start, if no motion)
  double frame_s = 0.02;
  double duration_s() const { return static_cast<double>(frames.size()) * frame_s; }
  int phase_at(int frame) const;
};

struct MotionLimits {
  model::ServoDegrees max_speed_deg_s{};  // at speed fraction 1
  model::ServoDegrees max_accel_deg_s2{};
};

/// Frame-level speed and acceleration of a motion from rest at `start` through `frames` back
/// to rest, as a fraction of the limits (<= 1 fits).
struct LimitUsage {
  double speed = 0.0;
  double accel = 0.0;
  int worst_joint = 0;
  int worst_frame = 0;
};
LimitUsage measure_limits(const model::ServoDegrees& start,
                          const std::vector<model::ServoDegrees>& frames,
                          const model::ServoDegrees& speed_deg_s,
                          const model::ServoDegrees& accel_deg_s2, double frame_s);

class Planner {
 public:
  struct Options {
    double frame_s = 0.02;
    double accel_deg_s2 = 0.0;  // 0 = each servo's own (URDF); else the lower of the two
    double default_speed_fraction = 0.6;
    std::size_t max_waypoints = 2000;
    std::size_t max_samples = 20000;
  };
  Planner(const model::ArmModel& model, Options options);

  const MotionLimits& limits() const { return limits_; }
  const model::ArmModel& model() const { return model_; }

  /// Every plan starts at `start` (the arm's command when the job starts). `object_yaw_rad`
  /// fills a PickPlace's unset yaw (the twin's measurement of the object), if known.
  Expected<Plan, PlanError> plan(const v1::JobSpec& spec, const model::ServoDegrees& start,
                                 std::optional<double> object_yaw_rad = {}) const;

  Expected<Plan, PlanError> joint_move(const v1::JointMove& m,
                                       const model::ServoDegrees& start) const;
  Expected<Plan, PlanError> home(const v1::Home& m, const model::ServoDegrees& start) const;
  Expected<Plan, PlanError> gripper(const v1::Gripper& m, const model::ServoDegrees& start) const;
  Expected<Plan, PlanError> pick_place(const v1::PickPlace& m, const model::ServoDegrees& start,
                                       std::optional<double> object_yaw_rad) const;
  Expected<Plan, PlanError> trajectory(const v1::Trajectory& m,
                                       const model::ServoDegrees& start) const;

  // Building blocks, exposed for tests. Frames exclude `from` and end exactly at the target.
  /// All joints arriving together, a synchronised trapezoidal (or triangular) profile.
  std::vector<model::ServoDegrees> straight_move(const model::ServoDegrees& from,
                                                 const model::ServoDegrees& to,
                                                 double speed_fraction) const;
  /// Time a dense joint path (samples[0] is the start) from rest to rest as fast as the limits
  /// allow; `cartesian_mm` (same length, optional) caps the gripper's speed at max_speed_mm_s.
  std::vector<model::ServoDegrees> time_path(const std::vector<model::ServoDegrees>& samples,
                                             double speed_fraction,
                                             const std::vector<Eigen::Vector3d>* cartesian_mm,
                                             double max_speed_mm_s) const;

 private:
  Expected<double, PlanError> speed_fraction(double requested, const std::string& field) const;
  model::ServoDegrees speed_at(double fraction) const;

  const model::ArmModel& model_;
  Options options_;
  MotionLimits limits_;
};

}  // namespace braccio::gateway
