#pragma once
// The planning room: motion requests turned into timed joint setpoints.
//
// Owns: the motion requests (motion_request.hpp), plans (plan.hpp), motion timing within the
// servos' limits (motion_timing.hpp), the pick and place sequence, Cartesian and joint
// trajectories (with the lab report's cscvn spline, spline.hpp), and the floor guard's check of
// every planned frame. SI units inside (metres, radians, seconds; servo degrees where a request
// names servo angles); no protobuf. May call: the arm model (braccio::model) only.
//
// Planner: every plan is a list of setpoints, one per servo frame, M1..M6 in servo degrees,
// within every servo's speed (the URDF's rated velocity, times the job's speed fraction) and
// acceleration, starting and ending at rest with a continuous velocity. It never moves
// anything: a plan that cannot be made is refused with the reason, the API field at fault and
// what is allowed. Immutable once built; safe to use from any thread.

#include <optional>
#include <string>
#include <vector>

#include "braccio/common/expected.hpp"
#include "braccio/model/arm_model.hpp"
#include "braccio/planning/motion_request.hpp"
#include "braccio/planning/motion_timing.hpp"
#include "braccio/planning/plan.hpp"
#include "braccio/planning/plan_interrupt.hpp"

namespace braccio::gateway {

class Planner {
 public:
  struct Options {
    double servo_frame_s = 0.0;           // the backend's (Backend::servo_frame_s()); must be > 0
    double accel_deg_s2 = 0.0;            // 0 = each servo's own (URDF); else the lower of the two
    double default_speed_fraction = 0.6;  // in [kMinSpeedFraction, 1]
    std::size_t max_waypoints = 2000;
    std::size_t max_samples = 20000;
    double max_job_duration_s = 600.0;  // no plan is longer (its frames are bounded by it)
  };
  /// The slowest a job may ask for, of each servo's rated speed: slower would make plans of
  /// unbounded length out of harmless-looking numbers.
  static constexpr double kMinSpeedFraction = 0.01;
  /// The slowest gripper speed a trajectory may cap at (m/s), for the same reason.
  static constexpr double kMinGripperSpeedMS = 0.001;

  /// Throws std::invalid_argument if options.servo_frame_s or max_job_duration_s is not
  /// positive or default_speed_fraction is outside [kMinSpeedFraction, 1]. The model must
  /// outlive the planner.
  Planner(const model::ArmModel& model, Options options);

  const MotionLimits& limits() const { return timing_.limits(); }
  const MotionTiming& timing() const { return timing_; }
  const model::ArmModel& model() const { return model_; }
  const Options& options() const { return options_; }

  /// Every plan starts at `start` (the arm's command when the job starts). `object_yaw_rad`
  /// fills a pick/place's unset yaw (a measurement of the object), if known. `interrupt` ends
  /// the planning early (kAbandoned, kTimedOut) when it says so.
  Expected<Plan, PlanError> plan(const MotionRequest& request, const model::ServoDegrees& start,
                                 std::optional<double> object_yaw_rad = {},
                                 const PlanInterrupt& interrupt = {}) const;

  Expected<Plan, PlanError> joint_move(const JointMoveRequest& m, const model::ServoDegrees& start,
                                       const PlanInterrupt& interrupt = {}) const;
  Expected<Plan, PlanError> home(const HomeRequest& m, const model::ServoDegrees& start,
                                 const PlanInterrupt& interrupt = {}) const;
  Expected<Plan, PlanError> gripper(const GripperRequest& m, const model::ServoDegrees& start,
                                    const PlanInterrupt& interrupt = {}) const;
  Expected<Plan, PlanError> pick_place(const PickPlaceRequest& m, const model::ServoDegrees& start,
                                       std::optional<double> object_yaw_rad,
                                       const PlanInterrupt& interrupt = {}) const;
  Expected<Plan, PlanError> trajectory(const TrajectoryRequest& m, const model::ServoDegrees& start,
                                       const PlanInterrupt& interrupt = {}) const;

  /// `requested` checked against [kMinSpeedFraction, 1] (0: the configured default).
  Expected<double, PlanError> speed_fraction(double requested, const std::string& field) const;

 private:
  Expected<Plan, PlanError> joint_trajectory(const TrajectoryRequest& m, double fraction,
                                             const model::ServoDegrees& start,
                                             const PlanInterrupt& interrupt) const;
  Expected<Plan, PlanError> cartesian_trajectory(const TrajectoryRequest& m, double fraction,
                                                 const model::ServoDegrees& start,
                                                 const PlanInterrupt& interrupt) const;

  const model::ArmModel& model_;
  Options options_;
  MotionTiming timing_;
};

}  // namespace braccio::gateway
