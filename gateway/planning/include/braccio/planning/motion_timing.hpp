#pragma once
// Motion timing: joint motions sampled at the servo frame rate within every servo's speed and
// acceleration, from rest to rest with a continuous velocity. Every motion is checked after it
// is sampled: the frame-to-frame differences (velocity) and their differences (acceleration)
// are measured on the frames themselves, including the rest before the first frame and after
// the last, and the timing is stretched until they fit.

#include <Eigen/Core>
#include <vector>

#include "braccio/common/expected.hpp"
#include "braccio/model/arm_model.hpp"
#include "braccio/planning/plan.hpp"

namespace braccio::gateway {

struct MotionLimits {
  model::ServoDegrees max_speed_deg_s{};  // at speed fraction 1
  model::ServoDegrees max_accel_deg_s2{};
};

/// Each servo's rated speed (the URDF's <limit velocity>) and acceleration (<braccio:servo
/// acceleration>), in servo degrees; `accel_cap_deg_s2` > 0 lowers the acceleration to it.
MotionLimits servo_limits(const model::ArmModel& model, double accel_cap_deg_s2);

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
                          const model::ServoDegrees& accel_deg_s2, double servo_frame_s);

/// Timed frames, or why they cannot be made (a motion longer than the maximum duration).
using TimedFrames = Expected<std::vector<model::ServoDegrees>, PlanError>;

class MotionTiming {
 public:
  /// Throws std::invalid_argument unless servo_frame_s and max_duration_s are positive. No
  /// motion is sampled into more frames than max_duration_s allows: frame counts are computed
  /// in floating point and checked before any is allocated.
  MotionTiming(MotionLimits limits, double servo_frame_s, double max_duration_s);

  const MotionLimits& limits() const { return limits_; }
  double servo_frame_s() const { return servo_frame_s_; }
  double max_duration_s() const { return max_duration_s_; }
  /// Fails with kLimitExceeded if `frames` servo frames would exceed the maximum duration.
  Expected<bool, PlanError> check_frame_count(double frames) const;
  /// The rated speeds times `fraction`.
  model::ServoDegrees speed_at(double fraction) const;

  // Frames exclude `from` and end exactly at the target.
  /// All joints arriving together, a synchronised trapezoidal (or triangular) profile.
  TimedFrames straight_move(const model::ServoDegrees& from, const model::ServoDegrees& to,
                            double speed_fraction) const;
  /// Time a dense joint path (samples[0] is the start) from rest to rest as fast as the limits
  /// allow; `cartesian_m` (same length, optional) caps the gripper's speed at max_speed_m_s.
  TimedFrames time_path(const std::vector<model::ServoDegrees>& samples, double speed_fraction,
                        const std::vector<Eigen::Vector3d>* cartesian_m,
                        double max_speed_m_s) const;

 private:
  MotionLimits limits_;
  double servo_frame_s_;
  double max_duration_s_;
};

}  // namespace braccio::gateway
