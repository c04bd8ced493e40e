#include "braccio/jobs/supervision.hpp"

#include <cmath>
#include <cstdio>
#include <sstream>

namespace braccio::gateway {
namespace {

constexpr double kYawSearchRadiusM = 0.04;
constexpr double kArrivedDeg = 1.0;
constexpr int kMaxSettleFrames = 25;

std::string mm(const Eigen::Vector3d& p_m) {
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(1);
  s << "(" << p_m.x() * 1e3 << ", " << p_m.y() * 1e3 << ", " << p_m.z() * 1e3 << ") mm";
  return s.str();
}

}  // namespace

std::optional<double> Supervisor::object_yaw_near(const MotionRequest& request,
                                                  const BackendState& state) const {
  const auto* pp = std::get_if<PickPlaceRequest>(&request);
  if (!pp || !caps_.object_poses) return {};
  std::optional<double> yaw;
  double best = kYawSearchRadiusM;
  for (const ObjectReport& o : state.objects) {
    const double d = (o.X_WO.translation() - pp->p_pick_m).head<2>().norm();
    if (d < best) {
      best = d;
      const Eigen::Matrix3d R = o.X_WO.rotation();
      yaw = std::atan2(R(1, 0), R(0, 0));
    }
  }
  return yaw;
}

std::optional<JobFailure> Supervisor::check_grasp(const Plan& plan, int idx, const BackendState& s,
                                                  Watch& watch) const {
  if (!plan.grasp || !caps_.grasp_state) return {};
  const GraspCheck& g = *plan.grasp;
  if (idx < g.lift_from || idx >= g.held_until) return {};
  if (watch.held_object.empty()) {
    const ObjectReport* held = nullptr;
    for (const ObjectReport& o : s.objects) {
      if (o.grasp == ObjectGrasp::kHeld || o.grasp == ObjectGrasp::kSlipping) {
        if (!held || o.name == g.object_hint) held = &o;
      }
    }
    if (!held && idx < g.held_from) return {};  // the squeeze may still be building
    if (!held) {
      std::string seen;
      for (const ObjectReport& o : s.objects) {
        seen += (seen.empty() ? "" : ", ") + o.name + " " + to_string(o.grasp) + " at " +
                mm(o.X_WO.translation());
      }
      return JobFailure{v1::GRASP_FAILED, "nothing grasped: the gripper closed at " +
                                              mm(g.p_pick_m) + " and lifted, but holds no object" +
                                              (seen.empty() ? std::string() : " (" + seen + ")") +
                                              "; give the pick point at the object's centre"};
    }
    watch.held_object = held->name;
    return {};
  }
  for (const ObjectReport& o : s.objects) {
    if (o.name != watch.held_object) continue;
    if (o.grasp == ObjectGrasp::kDropped || o.grasp == ObjectGrasp::kFree) {
      return JobFailure{v1::OBJECT_DROPPED, "the " + o.name + " left the gripper during '" +
                                                plan.phases[plan.phase_at(idx)].name + "' (now " +
                                                to_string(o.grasp) + " at " +
                                                mm(o.X_WO.translation()) +
                                                "); lower the speed fraction or squeeze harder"};
    }
  }
  return {};
}

std::optional<JobFailure> Supervisor::check_tracking(const BackendState& s, Watch& watch) const {
  if (!caps_.measured_joints || !s.measured) return {};
  for (int i = 0; i < model::kArmJointCount; ++i) {
    const double measured = (*s.measured)[i], commanded = s.commanded[i];
    double& since = watch.off_since_s[static_cast<std::size_t>(i)];
    if (std::abs(measured - commanded) <= kTrackingErrorDeg) {
      since = -1.0;
      continue;
    }
    if (since < 0.0) since = s.time_s;
    if (s.time_s - since + 1e-9 < kTrackingTimeS) continue;
    char buf[200];
    std::snprintf(buf, sizeof buf,
                  "M%d is not following: measured %.1f deg, commanded %.1f deg for %.2f s (a "
                  "stalled or blocked servo)",
                  i + 1, measured, commanded, s.time_s - since);
    return JobFailure{v1::BACKEND_FAULT, buf};
  }
  return {};
}

bool Supervisor::arrived(const BackendState& s, Watch& watch) const {
  if (!caps_.measured_joints || !s.measured) return true;
  if (++watch.settle_frames >= kMaxSettleFrames) return true;
  double off = 0.0;
  for (int i = 0; i < model::kArmJointCount; ++i)
    off = std::max(off, std::abs((*s.measured)[i] - s.commanded[i]));
  return off <= kArrivedDeg;
}

std::optional<Placement> Supervisor::placement(const MotionRequest& request, const BackendState& s,
                                               const Watch& watch) const {
  const auto* pp = std::get_if<PickPlaceRequest>(&request);
  if (!pp || !(caps_.object_poses || caps_.predicted_object_poses)) return {};
  const auto off = [&](const ObjectReport& o) {
    return (o.X_WO.translation() - pp->p_place_m).head<2>().norm();
  };
  const ObjectReport* placed = nullptr;
  for (const ObjectReport& o : s.objects) {
    if (!watch.held_object.empty() ? o.name == watch.held_object : !placed || off(o) < off(*placed))
      placed = &o;
  }
  if (!placed) return {};
  return Placement{placed->name, placed->X_WO.translation(), off(*placed), placed->predicted};
}

}  // namespace braccio::gateway
