#include "braccio/sim/scripted_pick_place.hpp"

#include <cmath>

#include "braccio/model/forward_kinematics.hpp"
#include "braccio/model/grasp_alignment.hpp"
#include "braccio/model/inverse_kinematics.hpp"
#include "braccio/model/units.hpp"

namespace braccio::sim {
namespace {

using model::JointPositions;

class Planner {
 public:
  Planner(const model::ArmModel& model, const ScriptOptions& options, double frame_s,
          const JointPositions& start)
      : model_(model), options_(options), q_(start) {
    script_.frame_s = frame_s;
  }

  void phase(std::string name) {
    script_.phases.push_back({std::move(name), static_cast<int>(script_.setpoints.size())});
  }

  // The top-down IK pose for the gripper centre at p, near the present pose.
  Expected<JointPositions, std::string> solve(const Eigen::Vector3d& p, double roll,
                                              double gripper) {
    model::IkRequest request;
    request.p_WG = p;
    request.strategy = model::IkStrategy::kTopDown;
    request.wrist_roll = roll;
    request.gripper = gripper;
    request.current = q_;
    const model::IkResult r = model::solve_ik(model_, request);
    if (!r) {
      return unexpected(script_.phases.back().name + ": " + r.error().message);
    }
    return r->q;
  }

  // Wrist roll that turns the fingers' closing axis onto the object's faces.
  double roll_to_align(const Eigen::Vector3d& p, double yaw, double gripper) {
    auto q0 = solve(p, 0.0, gripper);
    if (!q0) return 0.0;  // solve() will report it on the real move
    return model::wrist_roll_to_align(model_, *q0, yaw);
  }

  void hold(double seconds) {
    const int n = static_cast<int>(std::lround(seconds / script_.frame_s));
    for (int i = 0; i < n; ++i) script_.setpoints.push_back(q_);
  }

  // Joint-space move, all joints arriving together at `fraction` of the slowest one's rating.
  void joint_move(const JointPositions& target, double fraction) {
    double duration = 0.0;
    for (int i = 0; i < model::kJointCount; ++i) {
      const double rate = fraction * model_.actuated_joint(i).velocity;
      duration = std::max(duration, std::abs(target[i] - q_[i]) / rate);
    }
    const int n = std::max(1, static_cast<int>(std::ceil(duration / script_.frame_s)));
    const JointPositions from = q_;
    for (int k = 1; k <= n; ++k) {
      const double s = static_cast<double>(k) / n;
      script_.setpoints.push_back(from + s * (target - from));
    }
    q_ = target;
  }

  // The carry: one step command; the servos run to it at their own rated speed.
  void step_move(const JointPositions& target, double settle_s) {
    double travel_s = 0.0;
    for (int i = 0; i < model::kJointCount; ++i) {
      travel_s =
          std::max(travel_s, std::abs(target[i] - q_[i]) / model_.actuated_joint(i).velocity);
    }
    q_ = target;
    hold(travel_s + settle_s);
  }

  // Straight line of the gripper centre from `from` to `to`, IK at every frame.
  Expected<bool, std::string> line(const Eigen::Vector3d& from, const Eigen::Vector3d& to,
                                   double roll, double gripper) {
    const double length = (to - from).norm();
    const int n = std::max(
        1, static_cast<int>(std::ceil(length / options_.linear_speed_m_s / script_.frame_s)));
    for (int k = 1; k <= n; ++k) {
      auto q = solve(from + (to - from) * (static_cast<double>(k) / n), roll, gripper);
      if (!q) return unexpected(q.error());
      q_ = *q;
      script_.setpoints.push_back(q_);
    }
    return true;
  }

  void gripper(double position, double seconds) {
    q_[model::kGripper] = position;
    hold(seconds);
  }

  Expected<bool, std::string> task(const PickPlaceTask& t) {
    const ScriptOptions& o = options_;
    const double open = std::min(0.5 * t.grasp_width_m + o.open_clearance_m,
                                 model_.actuated_joint(model::kGripper).upper);
    const Eigen::Vector3d up_approach(0, 0, o.approach_height_m);
    const Eigen::Vector3d up_lift(0, 0, o.lift_height_m);
    const Eigen::Vector3d p_release = t.p_place + Eigen::Vector3d(0, 0, o.place_drop_m);
    const double roll =
        t.align_yaw ? roll_to_align(t.p_pick + up_approach, *t.align_yaw, open) : 0.0;
    const std::string& n = t.object;

    phase(n + ": approach");
    auto above = solve(t.p_pick + up_approach, roll, open);
    if (!above) return unexpected(above.error());
    joint_move(*above, o.joint_speed_fraction);
    hold(0.2);
    phase(n + ": descend");
    if (auto r = line(t.p_pick + up_approach, t.p_pick, roll, open); !r) return r;
    hold(0.2);
    phase(n + ": close");
    gripper(0.0, o.close_s);  // closed: the servo stops at the object and squeezes
    phase(n + ": lift");
    if (auto r = line(t.p_pick, t.p_pick + up_lift, roll, 0.0); !r) return r;
    phase(n + ": carry");
    auto carried = solve(t.p_place + up_lift, roll, 0.0);
    if (!carried) return unexpected(carried.error());
    step_move(*carried, o.carry_settle_s);
    phase(n + ": lower");
    if (auto r = line(t.p_place + up_lift, p_release, roll, 0.0); !r) return r;
    hold(0.2);
    phase(n + ": release");
    gripper(open, o.release_s);
    phase(n + ": retreat");
    if (auto r = line(p_release, p_release + up_approach, roll, open); !r) return r;
    return true;
  }

  Script take() { return std::move(script_); }

 private:
  const model::ArmModel& model_;
  ScriptOptions options_;
  JointPositions q_;
  Script script_;
};

}  // namespace

PickPlaceTask task_for(const ObjectSpec& object, const Eigen::Vector2d& place_xy,
                       double grasp_raise_m) {
  PickPlaceTask t;
  t.object = object.name;
  t.p_pick = object.X_WO.translation() + Eigen::Vector3d(0, 0, grasp_raise_m);
  t.p_place = Eigen::Vector3d(place_xy.x(), place_xy.y(), t.p_pick.z());
  if (object.shape == ObjectSpec::Shape::kBox) {
    t.grasp_width_m = object.size_m.head<2>().maxCoeff();
    const Eigen::Vector3d x = object.X_WO.rotation().col(0);
    t.align_yaw = std::atan2(x.y(), x.x());
  } else {
    t.grasp_width_m = object.diameter_m;
  }
  return t;
}

Eigen::Vector2d quarter_turn_target(const ObjectSpec& object) {
  const double sign = object.shape == ObjectSpec::Shape::kSphere ? -1.0 : 1.0;
  const Eigen::Vector3d p = object.X_WO.translation();
  return {-sign * p.y(), sign * p.x()};
}

std::vector<PickPlaceTask> quarter_turn_tasks(const Scene& scene) {
  std::vector<PickPlaceTask> tasks;
  for (const ObjectSpec& o : scene.objects) {
    const double raise = o.shape == ObjectSpec::Shape::kBox ? 0.005 : 0.0;
    tasks.push_back(task_for(o, quarter_turn_target(o), raise));
  }
  return tasks;
}

const ScriptPhase& Script::phase_at(int frame) const {
  std::size_t i = 0;
  while (i + 1 < phases.size() && phases[i + 1].first_frame <= frame) ++i;
  return phases[i];
}

Expected<Script, std::string> plan_pick_place(const model::ArmModel& model,
                                              const std::vector<PickPlaceTask>& tasks,
                                              const model::JointPositions& start,
                                              const ScriptOptions& options, double frame_s) {
  Planner planner(model, options, frame_s, start);
  for (const PickPlaceTask& t : tasks) {
    if (auto r = planner.task(t); !r) return unexpected(r.error());
  }
  planner.phase("settle");
  planner.hold(options.settle_s);
  return planner.take();
}

}  // namespace braccio::sim
