// Pick and place: approach above the object, descend, close, lift, transfer, descend, open,
// retreat; the hand at one approach angle from the grasp to the release where one exists.

#include <algorithm>
#include <cmath>

#include "braccio/model/grasp_alignment.hpp"
#include "braccio/model/units.hpp"
#include "braccio/planning/planner.hpp"
#include "plan_support.hpp"

namespace braccio::gateway {

using namespace planning_detail;
using model::JointPositions;

namespace {

// Pick and place timing. The servos follow within a frame or two (their acceleration is the
// planner's), so short pauses do: settle before the gripper moves, let the squeeze build before
// lifting (the pads meet the object before the close command ends: it aims 3 mm inside), let
// the pads clear the object.
constexpr double kLineSpeedMS = 0.6;  // cap on the gripper's speed on the vertical lines
constexpr double kSettleS = 0.02;
constexpr double kSqueezeS = 0.04;
constexpr double kReleaseS = 0.04;
constexpr double kDefaultApproachM = 0.060;
constexpr double kLineStepM = 0.002;  // IK every 2 mm on the vertical lines

/// The Braccio kit's objects: the 40 mm ball and the 30 mm box (0: unknown).
double object_size_m(ObjectKind kind) {
  switch (kind) {
    case ObjectKind::kBall:
      return 0.040;
    case ObjectKind::kBox:
      return 0.030;
    case ObjectKind::kUnknown:
      break;
  }
  return 0.0;
}

/// The gripper's settings for one pick and place, checked.
struct Grip {
  double closed_m = 0.0;  // finger position when holding
  double open_m = 0.0;    // finger position before the grasp and after the release
};

Expected<Grip, PlanError> grip_for(const model::ArmModel& model, const PickPlaceRequest& m) {
  const model::Joint& g = model.actuated_joint(model::kGripper);
  Grip grip;
  if (m.grip_servo_deg != 0.0) {
    const model::ServoRange r = model::servo_range(model, model::kGripper);
    if (!std::isfinite(m.grip_servo_deg) || m.grip_servo_deg < r.low_deg ||
        m.grip_servo_deg > r.high_deg) {
      return refuse(PlanFailure::kInvalidArgument,
                    "pick_place.grip_servo_deg = " + fmt(m.grip_servo_deg) + " is outside M6's " +
                        fmt(r.low_deg, 0) + ".." + fmt(r.high_deg, 0) + " (0 = fully closed)",
                    "pick_place.grip_servo_deg");
    }
    grip.closed_m = g.servo->to_joint(m.grip_servo_deg);
  }
  const double object_m = object_size_m(m.object);
  const double width_m = m.open_width_m != 0.0 ? m.open_width_m
                         : object_m > 0.0      ? object_m + 0.024
                                               : 2.0 * g.upper;
  if (m.grip_servo_deg == 0.0 && object_m > 0.0) {
    // Close to just inside the object rather than all the way: the servo stalls on it all the
    // same (3 mm per pad is past its proportional band, so it squeezes with its full force),
    // and the pads get there and back sooner.
    grip.closed_m = std::max(0.0, object_m / 2.0 - 0.003);
  }
  if (!std::isfinite(width_m) || width_m <= 0.0 || width_m > 2.0 * g.upper + 1e-12) {
    return refuse(PlanFailure::kInvalidArgument,
                  "pick_place.open_width_mm = " + fmt(model::m_to_mm(m.open_width_m)) +
                      " is outside 0..." + fmt(2.0 * model::m_to_mm(g.upper), 0) + " mm",
                  "pick_place.open_width_mm");
  }
  grip.open_m = std::min(width_m / 2.0, g.upper);
  return grip;
}

}  // namespace

Expected<Plan, PlanError> Planner::pick_place(const PickPlaceRequest& m, const ServoDegrees& start,
                                              std::optional<double> object_yaw_rad,
                                              const PlanInterrupt& interrupt) const {
  if (auto ok = check_in_bounds(model_, m.p_pick_m, "the pick point", "pick_place.pick"); !ok)
    return unexpected(ok.error());
  if (auto ok = check_in_bounds(model_, m.p_place_m, "the place point", "pick_place.place"); !ok)
    return unexpected(ok.error());
  auto f = speed_fraction(m.speed_fraction, "pick_place.speed_fraction");
  if (!f) return unexpected(f.error());
  const double approach_m = m.approach_height_m == 0.0 ? kDefaultApproachM : m.approach_height_m;
  if (!std::isfinite(approach_m) || approach_m < 0.010 - 1e-12 || approach_m > 0.200 + 1e-12) {
    return refuse(PlanFailure::kInvalidArgument,
                  "pick_place.approach_height_mm = " + fmt(model::m_to_mm(m.approach_height_m)) +
                      " is outside 10..200 mm (0 for the default 60)",
                  "pick_place.approach_height_mm");
  }
  auto grip = grip_for(model_, m);
  if (!grip) return unexpected(grip.error());
  const double grip_m = grip->closed_m, open_m = grip->open_m;
  const model::Joint& g = model_.actuated_joint(model::kGripper);
  std::optional<double> yaw;
  if (m.object_yaw_rad) {
    if (!std::isfinite(*m.object_yaw_rad) ||
        std::abs(*m.object_yaw_rad) > 2.0 * model::kPi + 1e-9) {
      return refuse(PlanFailure::kInvalidArgument,
                    "pick_place.object_yaw_deg must be a finite angle in -360..360 degrees",
                    "pick_place.object_yaw_deg");
    }
    yaw = m.object_yaw_rad;
  } else if (m.object == ObjectKind::kBox) {
    yaw = object_yaw_rad;
  }

  const Eigen::Vector3d p_pick = m.p_pick_m, p_place = m.p_place_m;
  const Eigen::Vector3d up(0, 0, approach_m);
  const double frame_s = options_.servo_frame_s;
  // The vertical lines near the objects: the servos' speed bounds them before this does.
  const double line_speed_m_s = kLineSpeedMS * *f;

  JointPositions q_now;
  if (auto q0 = model::servo_to_joints(model_, start)) {
    q_now = *q0;
  } else {
    return refuse(PlanFailure::kArmState,
                  "the arm's present command is out of range: " + q0.error());
  }

  // The approach angle the hand keeps from above the pick to the place, so a held object is put
  // down with the attitude it was picked up with (set below; empty: top_down at every point).
  std::optional<double> held_approach;
  auto solve = [&](const Eigen::Vector3d& p, double roll, double finger, const std::string& what,
                   const std::string& field) -> Expected<JointPositions, PlanError> {
    model::IkRequest req;
    req.p_WG = p;
    req.wrist_roll = roll;
    req.gripper = finger;
    req.current = q_now;
    if (held_approach) {
      req.strategy = model::IkStrategy::kGivenApproach;
      req.approach_angle = *held_approach;
      if (const model::IkResult at = model::solve_ik(model_, req)) return at->q;
    }
    req.strategy = model::IkStrategy::kTopDown;  // no pose at that angle here: the nearest to down
    const model::IkResult r = model::solve_ik(model_, req);
    if (!r) {
      return refuse(failure_for(r.error().reason),
                    what + " " + fmt_mm(p) + ": " + r.error().message, field);
    }
    return r->q;
  };

  // The pick and place points themselves first: their refusal is the one a person can act on.
  if (auto q = solve(p_pick, 0.0, open_m, "the pick point", "pick_place.pick"); !q)
    return unexpected(q.error());
  if (auto q = solve(p_place, 0.0, grip_m, "the place point", "pick_place.place"); !q)
    return unexpected(q.error());

  // Wrist roll that turns the fingers' closing axis onto the box's faces.
  double roll = 0.0;
  if (yaw) {
    auto q0 = solve(p_pick + up, 0.0, open_m, "above the pick point", "pick_place.pick");
    if (!q0) return unexpected(q0.error());
    roll = model::wrist_roll_to_align(model_, *q0, *yaw);
  }

  std::vector<std::string> warnings;
  {
    // What matters is the attitude at the grasp and at the release; on the way the lines and
    // moves keep that angle where they can and come as close to down as they can elsewhere.
    std::vector<model::IkRequest> held(2);
    held[0].p_WG = p_pick;
    held[0].gripper = open_m;
    held[1].p_WG = p_place;
    held[1].gripper = grip_m;
    for (model::IkRequest& r : held) {
      r.wrist_roll = roll;
      r.current = q_now;
    }
    if (auto common = model::solve_ik_common_approach(model_, held)) {
      held_approach = (*common)[0].approach_angle;
    } else if (m.object != ObjectKind::kBall) {
      // Typically a pick in front of the base and a place behind it: the arm reaches back over
      // itself, which mirrors the hand's tilt. Say by how much the object will be tilted.
      auto pick_q = solve(p_pick, roll, open_m, "the pick point", "pick_place.pick");
      auto place_q = solve(p_place, roll, grip_m, "the place point", "pick_place.place");
      if (pick_q && place_q) {
        const auto tilt = [](const JointPositions& q) {
          return q[model::kShoulder] + q[model::kElbow] + q[model::kWristPitch];
        };
        warnings.push_back(
            "no one approach angle reaches both the pick and the place point: the "
            "object is put down with the hand tilted " +
            fmt(std::abs(model::rad_to_deg(
                    std::remainder(tilt(*place_q) - tilt(*pick_q), 2 * model::kPi))),
                1) +
            " deg from its attitude at the pick, and may not sit level (a place "
            "on the pick's side of the base keeps it level)");
      }
    }
  }

  Builder b(start, interrupt);
  auto servo = [&](const JointPositions& q) { return model::joints_to_servo(model_, q); };
  // A straight vertical line of the gripper centre, IK every 2 mm.
  auto line = [&](const Eigen::Vector3d& from, const Eigen::Vector3d& to, double finger,
                  const std::string& what, const std::string& field) -> Expected<bool, PlanError> {
    const int n = std::max(1, static_cast<int>(std::ceil((to - from).norm() / kLineStepM)));
    std::vector<ServoDegrees> samples{b.now()};
    std::vector<Eigen::Vector3d> cart{from};
    for (int k = 1; k <= n; ++k) {
      const Eigen::Vector3d p = from + (to - from) * (static_cast<double>(k) / n);
      auto q = solve(p, roll, finger, what, field);
      if (!q) return unexpected(q.error());
      q_now = *q;
      samples.push_back(servo(*q));
      cart.push_back(p);
    }
    b.append(timing_.time_path(samples, *f, &cart, line_speed_m_s));
    return true;
  };
  auto move_to = [&](const JointPositions& q) {
    b.append(timing_.straight_move(b.now(), servo(q), *f));
    q_now = q;
  };
  auto grip_to = [&](double finger_m, double hold_s) {
    ServoDegrees t = b.now();
    t[model::kGripper] = g.servo->to_servo(finger_m);
    b.append(timing_.straight_move(b.now(), t, *f));
    q_now[model::kGripper] = finger_m;
    b.hold(hold_s, frame_s);
  };

  b.phase("approach");
  auto above_pick = solve(p_pick + up, roll, open_m, "above the pick point", "pick_place.pick");
  if (!above_pick) return unexpected(above_pick.error());
  move_to(*above_pick);
  b.phase("descend");
  if (auto r = line(p_pick + up, p_pick, open_m, "the pick point", "pick_place.pick"); !r)
    return unexpected(r.error());
  b.hold(kSettleS, frame_s);
  b.phase("close");
  grip_to(grip_m, kSqueezeS);
  const int lift_from = b.frame_count();
  b.phase("lift");
  if (auto r = line(p_pick, p_pick + up, grip_m, "above the pick point", "pick_place.pick"); !r)
    return unexpected(r.error());
  const int held_from = b.frame_count();
  b.phase("transfer");
  auto above_place = solve(p_place + up, roll, grip_m, "above the place point", "pick_place.place");
  if (!above_place) return unexpected(above_place.error());
  move_to(*above_place);
  b.phase("descend");
  const Eigen::Vector3d p_release = p_place + Eigen::Vector3d(0, 0, 0.0005);
  if (auto r = line(p_place + up, p_release, grip_m, "the place point", "pick_place.place"); !r)
    return unexpected(r.error());
  b.hold(kSettleS, frame_s);
  const int held_until = b.frame_count();
  b.phase("open");
  grip_to(open_m, kReleaseS);
  b.phase("retreat");
  if (auto r = line(p_release, p_release + up, open_m, "above the place point", "pick_place.place");
      !r)
    return unexpected(r.error());

  auto taken = b.take(timing_);
  if (!taken) return unexpected(taken.error());
  Plan plan = std::move(*taken);
  GraspCheck check;
  check.lift_from = lift_from;
  check.held_from = held_from;
  check.held_until = held_until;
  check.p_pick_m = p_pick;
  check.object_hint = to_string(m.object);
  plan.grasp = check;
  plan.warnings = std::move(warnings);
  if (auto ok = check_frames(model_, plan, "pick_place", interrupt); !ok)
    return unexpected(ok.error());
  return plan;
}

}  // namespace braccio::gateway
