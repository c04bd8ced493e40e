#pragma once
// The planner's private helpers: messages, refusals, and the phase-by-phase plan builder.

#include <cmath>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "braccio/model/floor_guard.hpp"
#include "braccio/model/inverse_kinematics.hpp"
#include "braccio/model/servo_calibration.hpp"
#include "braccio/planning/motion_timing.hpp"
#include "braccio/planning/plan.hpp"
#include "braccio/planning/plan_interrupt.hpp"

namespace braccio::gateway::planning_detail {

using model::ServoDegrees;

inline std::string fmt(double v, int digits = 1) {
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(digits);
  s << v;
  return s.str();
}

/// A point given in metres, written in millimetres for a person.
inline std::string fmt_mm(const Eigen::Vector3d& p_m) {
  return "(" + fmt(p_m.x() * 1e3) + ", " + fmt(p_m.y() * 1e3) + ", " + fmt(p_m.z() * 1e3) + ") mm";
}

/// A point in millimetres as a person would write it, however large ("(1e+308, 0, 20) mm").
inline std::string fmt_mm_any(const Eigen::Vector3d& p_m) {
  std::ostringstream s;
  s << "(" << p_m.x() * 1e3 << ", " << p_m.y() * 1e3 << ", " << p_m.z() * 1e3 << ") mm";
  return s.str();
}

inline Unexpected<PlanError> refuse(PlanFailure failure, std::string message,
                                    std::string field = {}) {
  return unexpected(PlanError{failure, std::move(message), std::move(field)});
}

inline PlanFailure failure_for(model::IkFailureReason r) {
  switch (r) {
    case model::IkFailureReason::kNonFiniteInput:
      return PlanFailure::kInvalidArgument;
    case model::IkFailureReason::kOutsideWorkspace:
      return PlanFailure::kOutsideWorkspace;
    case model::IkFailureReason::kBelowFloor:
      return PlanFailure::kBelowFloor;
    case model::IkFailureReason::kBeyondReach:
    case model::IkFailureReason::kJointLimit:
      break;
  }
  return PlanFailure::kUnreachable;
}

// A point must lie in the bounding box of the workspace's sphere (about the base's foot) before
// any arithmetic is done with it: a coordinate of 1e308 mm is finite, but its square is not.
// Points under the table stay in the box so that the floor guard names them.
inline Expected<bool, PlanError> check_in_bounds(const model::ArmModel& model,
                                                 const Eigen::Vector3d& p_m,
                                                 const std::string& what,
                                                 const std::string& field) {
  const double r = model.workspace().radius;
  if (std::abs(p_m.x()) <= r && std::abs(p_m.y()) <= r && std::abs(p_m.z()) <= r) return true;
  return refuse(PlanFailure::kOutsideWorkspace,
                what + " " + fmt_mm_any(p_m) +
                    " is outside the workspace's bounding box: x, y and z within +-" +
                    fmt(r * 1e3, 0) + " mm",
                field);
}

// Builds a plan phase by phase, tracking the arm's command at the end of what is planned. The
// first motion that cannot be timed (or an interrupt between two) is kept and returned by
// take(), so the phases read as a plain sequence.
class Builder {
 public:
  Builder(const ServoDegrees& start, const PlanInterrupt& interrupt)
      : now_(start), interrupt_(interrupt) {
    plan_.end = start;
  }
  void phase(std::string name) {
    plan_.phases.push_back({std::move(name), static_cast<int>(plan_.frames.size())});
  }
  void append(const TimedFrames& frames) {
    if (!frames) {
      if (!failure_) failure_ = frames.error();
      return;
    }
    append(*frames);
  }
  /// False (and the interrupt kept as the failure) if the planning must end now.
  bool go_on() {
    if (failure_) return false;
    failure_ = interrupt_.check();
    return !failure_;
  }
  void append(const std::vector<ServoDegrees>& frames) {
    if (!go_on()) return;
    plan_.frames.insert(plan_.frames.end(), frames.begin(), frames.end());
    if (!frames.empty()) now_ = frames.back();
  }
  void hold(double seconds, double servo_frame_s) {
    const int n = static_cast<int>(std::lround(seconds / servo_frame_s));
    for (int i = 0; i < n; ++i) plan_.frames.push_back(now_);
  }
  const ServoDegrees& now() const { return now_; }
  int frame_count() const { return static_cast<int>(plan_.frames.size()); }
  /// The plan, or the first failure; the whole plan is held to the maximum duration too.
  Expected<Plan, PlanError> take(const MotionTiming& timing) {
    if (failure_) return unexpected(*failure_);
    if (auto ok = timing.check_frame_count(static_cast<double>(plan_.frames.size())); !ok)
      return unexpected(ok.error());
    plan_.servo_frame_s = timing.servo_frame_s();
    plan_.end = now_;
    if (plan_.phases.empty()) plan_.phases.push_back({"move", 0});
    return std::move(plan_);
  }

 private:
  ServoDegrees now_;
  const PlanInterrupt& interrupt_;
  Plan plan_;
  std::optional<PlanError> failure_;
};

// Checks every frame against the joint ranges and the floor guard; the message names the
// phase and the time.
inline Expected<bool, PlanError> check_frames(const model::ArmModel& model, const Plan& plan,
                                              const std::string& field,
                                              const PlanInterrupt& interrupt) {
  for (std::size_t k = 0; k < plan.frames.size(); ++k) {
    if (k % 64 == 0) {
      if (auto stop = interrupt.check()) return unexpected(*stop);
    }
    const auto where = [&] {
      return "phase '" + plan.phases[plan.phase_at(static_cast<int>(k))].name +
             "' at t = " + fmt(static_cast<double>(k) * plan.servo_frame_s, 2) + " s: ";
    };
    auto q = model::servo_to_joints(model, plan.frames[k]);
    if (!q) return refuse(PlanFailure::kUnreachable, where() + q.error(), field);
    if (auto v = model::check_floor(model, *q))
      return refuse(PlanFailure::kBelowFloor, where() + v->message, field);
  }
  return true;
}

}  // namespace braccio::gateway::planning_detail
