#pragma once
// The planner's private helpers: messages, refusals, and the phase-by-phase plan builder.

#include <cmath>
#include <sstream>
#include <string>
#include <vector>

#include "braccio/model/floor_guard.hpp"
#include "braccio/model/inverse_kinematics.hpp"
#include "braccio/model/servo_calibration.hpp"
#include "braccio/planning/plan.hpp"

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

// Builds a plan phase by phase, tracking the arm's command at the end of what is planned.
class Builder {
 public:
  explicit Builder(const ServoDegrees& start) : now_(start) { plan_.end = start; }
  void phase(std::string name) {
    plan_.phases.push_back({std::move(name), static_cast<int>(plan_.frames.size())});
  }
  void append(const std::vector<ServoDegrees>& frames) {
    plan_.frames.insert(plan_.frames.end(), frames.begin(), frames.end());
    if (!frames.empty()) now_ = frames.back();
  }
  void hold(double seconds, double servo_frame_s) {
    const int n = static_cast<int>(std::lround(seconds / servo_frame_s));
    for (int i = 0; i < n; ++i) plan_.frames.push_back(now_);
  }
  const ServoDegrees& now() const { return now_; }
  int frame_count() const { return static_cast<int>(plan_.frames.size()); }
  Plan take(double servo_frame_s) {
    plan_.servo_frame_s = servo_frame_s;
    plan_.end = now_;
    if (plan_.phases.empty()) plan_.phases.push_back({"move", 0});
    return std::move(plan_);
  }

 private:
  ServoDegrees now_;
  Plan plan_;
};

// Checks every frame against the joint ranges and the floor guard; the message names the
// phase and the time.
inline Expected<bool, PlanError> check_frames(const model::ArmModel& model, const Plan& plan,
                                              const std::string& field) {
  for (std::size_t k = 0; k < plan.frames.size(); ++k) {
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
