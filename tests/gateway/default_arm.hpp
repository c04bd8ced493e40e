#pragma once
// The arm most gateway tests plan for: assets/braccio.urdf, its planner on the default limits
// and the 20 ms servo frame (the fake backend's, the twin's and the Mega's), its home pose, and
// the lab report's ball pick and place.
// Loaded once per test binary, on first use.

#include "braccio/common/build_paths.hpp"
#include "braccio/model/arm_model.hpp"
#include "braccio/model/servo_calibration.hpp"
#include "braccio/planning/planner.hpp"

namespace braccio::gateway::test_support {

inline constexpr double kServoFrameS = 0.020;

inline const model::ArmModel& arm() {
  static const model::ArmModel m = model::ArmModel::load(braccio::build_paths::urdf());
  return m;
}

inline const Planner& planner() {
  static const Planner p(arm(), Planner::Options{.servo_frame_s = kServoFrameS});
  return p;
}

/// The arm's home pose, in servo degrees.
inline model::ServoDegrees home() { return model::joints_to_servo(arm(), arm().home()); }

/// The lab report's first task: the ball picked at (-130, -130) mm, its centre `pick_z_m` over
/// the table (20 mm: where it rests), and put at (-130, 130, 20) mm.
inline PickPlaceRequest ball_pick_request(double pick_z_m = 0.020) {
  PickPlaceRequest r;
  r.p_pick_m = {-0.130, -0.130, pick_z_m};
  r.p_place_m = {-0.130, 0.130, 0.020};
  r.object = ObjectKind::kBall;
  return r;
}

}  // namespace braccio::gateway::test_support
