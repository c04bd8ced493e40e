// Trajectories: joint waypoints at given times (a curve per joint: a clamped cubic spline,
// straight segments or a shape-preserving cubic; checked against the servos' limits), or Cartesian
// waypoints of the gripper centre (the lab report's cscvn spline, sampled, solved by IK and timed
// within the limits).

#include <algorithm>
#include <cmath>
#include <optional>

#include "braccio/model/units.hpp"
#include "braccio/planning/planner.hpp"
#include "braccio/planning/spline.hpp"
#include "plan_support.hpp"

namespace braccio::gateway {

using namespace planning_detail;
using model::JointPositions;

namespace {

constexpr int kN = model::kJointCount;
constexpr double kDefaultSampleStepM = 0.002;
constexpr double kMaxSampleJumpDeg = 45.0;  // between two IK samples: a change of branch

double max_abs_diff(const ServoDegrees& a, const ServoDegrees& b, int count = kN) {
  double m = 0.0;
  for (int i = 0; i < count; ++i) m = std::max(m, std::abs(a[i] - b[i]));
  return m;
}

// One servo's curve y(t) through (t_i, y_i), t increasing, as api.proto's Interpolation says:
// each starts and ends at rest (zero slope at both ends, where the approach leaves the arm).
// - kCubicSpline: the clamped cubic spline (its second derivatives m_ from a tridiagonal system);
// - kLinear: straight segments;
// - kShapePreserving: Fritsch and Carlson's monotone cubic Hermite (MATLAB's pchip): the slope at
//   an interior point is 0 where the data turns there, else the weighted harmonic mean of its
//   two secants, which keeps each piece monotone and so between its two end values.
class JointCurve {
 public:
  JointCurve(Interpolation kind, std::vector<double> t, std::vector<double> y)
      : kind_(kind), t_(std::move(t)), y_(std::move(y)) {
    const std::size_t n = t_.size();
    d_.assign(n, 0.0);
    if (n < 2) return;
    if (kind_ == Interpolation::kShapePreserving) {
      for (std::size_t i = 1; i + 1 < n; ++i) {
        const double h0 = t_[i] - t_[i - 1], h1 = t_[i + 1] - t_[i];
        const double s0 = (y_[i] - y_[i - 1]) / h0, s1 = (y_[i + 1] - y_[i]) / h1;
        if (s0 * s1 <= 0.0) continue;  // a turn or a flat: no slope, no overshoot
        const double w0 = 2.0 * h1 + h0, w1 = h1 + 2.0 * h0;
        d_[i] = (w0 + w1) / (w0 / s0 + w1 / s1);
      }
      return;
    }
    if (kind_ != Interpolation::kCubicSpline) return;
    // Tridiagonal system for the second derivatives (Thomas algorithm).
    std::vector<double> a(n), b(n), c(n), r(n);
    for (std::size_t i = 0; i < n; ++i) {
      const double h0 = i > 0 ? t_[i] - t_[i - 1] : 0.0;
      const double h1 = i + 1 < n ? t_[i + 1] - t_[i] : 0.0;
      const double s0 = i > 0 ? (y_[i] - y_[i - 1]) / h0 : 0.0;  // clamped: slope 0 outside
      const double s1 = i + 1 < n ? (y_[i + 1] - y_[i]) / h1 : 0.0;
      a[i] = h0;
      b[i] = 2.0 * (h0 + h1);
      c[i] = h1;
      r[i] = 6.0 * (s1 - s0);
    }
    for (std::size_t i = 1; i < n; ++i) {
      const double w = a[i] / b[i - 1];
      b[i] -= w * c[i - 1];
      r[i] -= w * r[i - 1];
    }
    d_[n - 1] = r[n - 1] / b[n - 1];
    for (std::size_t i = n - 1; i-- > 0;) d_[i] = (r[i] - c[i] * d_[i + 1]) / b[i];
  }

  double operator()(double t) const {
    // The piece [t_i, t_i+1] holding t (the last one past the end).
    const auto after = std::upper_bound(t_.begin() + 1, t_.end() - 1, t);
    const std::size_t i = static_cast<std::size_t>(after - t_.begin()) - 1;
    const double h = t_[i + 1] - t_[i];
    const double u = (t - t_[i]) / h;  // 0..1 along the piece
    switch (kind_) {
      case Interpolation::kLinear:
        return y_[i] + u * (y_[i + 1] - y_[i]);
      case Interpolation::kShapePreserving: {
        const double u2 = u * u, u3 = u2 * u;
        const double y = (2 * u3 - 3 * u2 + 1) * y_[i] + (u3 - 2 * u2 + u) * h * d_[i] +
                         (-2 * u3 + 3 * u2) * y_[i + 1] + (u3 - u2) * h * d_[i + 1];
        // Between the two exactly, as the monotone piece is; rounding must not step a servo
        // recorded at its limit past it.
        return std::clamp(y, std::min(y_[i], y_[i + 1]), std::max(y_[i], y_[i + 1]));
      }
      case Interpolation::kCubicSpline:
        break;
    }
    const double a = 1.0 - u, b = u;
    return a * y_[i] + b * y_[i + 1] +
           ((a * a * a - a) * d_[i] + (b * b * b - b) * d_[i + 1]) * (h * h / 6.0);
  }

 private:
  Interpolation kind_;
  std::vector<double> t_, y_;
  std::vector<double> d_;  // kCubicSpline: second derivatives; kShapePreserving: slopes
};

/// A Cartesian path sample: where, which piece of the spline (between waypoints[piece] and
/// waypoints[piece + 1]) it lies on, and the waypoint it is, if it is one (else -1).
struct PathSample {
  Eigen::Vector3d p_m;
  int piece;
  int waypoint = -1;
};

/// Where a sample lies, for a person ("waypoints[2] at ..." or "the path between waypoints[1]
/// and waypoints[2], at ...") and as Error.field: the waypoint itself, or the segment.
struct SampleWhere {
  std::string text;
  std::string field;
};

SampleWhere where_is(const PathSample& s, int k, int total) {
  const std::string at = fmt_mm(s.p_m);
  if (s.waypoint >= 0) {
    const std::string w = "waypoints[" + std::to_string(s.waypoint) + "]";
    return {w + " at " + at, "trajectory." + w};
  }
  const std::string a = std::to_string(s.piece), b = std::to_string(s.piece + 1);
  return {"the path between waypoints[" + a + "] and waypoints[" + b + "], at " + at + " (sample " +
              std::to_string(k) + " of " + std::to_string(total) + ")",
          "trajectory.waypoints[" + a + ".." + b + "]"};
}

}  // namespace

Expected<Plan, PlanError> Planner::trajectory(const TrajectoryRequest& m, const ServoDegrees& start,
                                              const PlanInterrupt& interrupt) const {
  auto f = speed_fraction(m.speed_fraction, "trajectory.speed_fraction");
  if (!f) return unexpected(f.error());
  const bool cartesian = !m.waypoints_m.empty();
  const bool joint = !m.joint_waypoints.empty();
  if (cartesian == joint) {
    return refuse(
        PlanFailure::kInvalidArgument,
        cartesian ? "trajectory: give waypoints or joint_waypoints, not both"
                  : "trajectory: no waypoints: give at least 2 waypoints (mm) or joint_waypoints",
        "trajectory.waypoints");
  }
  const std::size_t count = cartesian ? m.waypoints_m.size() : m.joint_waypoints.size();
  if (count > options_.max_waypoints) {
    return refuse(PlanFailure::kInvalidArgument,
                  "trajectory: " + std::to_string(count) + " waypoints exceed the limit of " +
                      std::to_string(options_.max_waypoints),
                  cartesian ? "trajectory.waypoints" : "trajectory.joint_waypoints");
  }
  return joint ? joint_trajectory(m, *f, start, interrupt)
               : cartesian_trajectory(m, *f, start, interrupt);
}

Expected<Plan, PlanError> Planner::joint_trajectory(const TrajectoryRequest& m, double fraction,
                                                    const ServoDegrees& start,
                                                    const PlanInterrupt& interrupt) const {
  const double frame_s = options_.servo_frame_s;
  std::vector<double> times;
  std::vector<ServoDegrees> points;
  for (std::size_t w = 0; w < m.joint_waypoints.size(); ++w) {
    const JointWaypoint& jw = m.joint_waypoints[w];
    const std::string field = "trajectory.joint_waypoints[" + std::to_string(w) + "]";
    auto q = model::servo_to_joints(model_, jw.servo_deg);
    if (!q) return refuse(PlanFailure::kInvalidArgument, field + ": " + q.error(), field);
    if (auto v = model::check_floor(model_, *q))
      return refuse(PlanFailure::kBelowFloor, field + ": " + v->message, field);
    if (!std::isfinite(jw.time_s) || jw.time_s < 0.0 || (w > 0 && jw.time_s <= times.back())) {
      return refuse(
          PlanFailure::kInvalidArgument,
          field + ".time_s = " + fmt(jw.time_s, 3) + ": times must be finite, >= 0 and increasing" +
              (w > 0 ? " (the previous is " + fmt(times.back(), 3) + " s)" : std::string()),
          field + ".time_s");
    }
    times.push_back(jw.time_s);
    points.push_back(jw.servo_deg);
  }
  Builder b(start, interrupt);
  b.phase("approach");
  b.append(timing_.straight_move(start, points.front(), fraction));
  if (points.size() >= 2) {
    b.phase("track");
    const double t0 = times.front();
    for (double& t : times) t -= t0;
    const double T = times.back();
    if (auto ok = timing_.check_frame_count(std::round(T / frame_s)); !ok) {
      PlanError e = ok.error();
      e.field = "trajectory.joint_waypoints[" + std::to_string(times.size() - 1) + "].time_s";
      return unexpected(e);
    }
    const int n = std::max(1, static_cast<int>(std::lround(T / frame_s)));
    std::vector<JointCurve> splines;
    for (int i = 0; i < kN; ++i) {
      std::vector<double> y;
      for (const ServoDegrees& p : points) y.push_back(p[i]);
      splines.emplace_back(m.interpolation, times, y);
    }
    std::vector<ServoDegrees> frames;
    for (int k = 1; k <= n; ++k) {
      const double t = T * k / n;
      ServoDegrees s{};
      for (int i = 0; i < kN; ++i) s[i] = k == n ? points.back()[i] : splines[i](t);
      frames.push_back(s);
    }
    // The waypoints' own timing, held to the job's speed fraction like every other motion.
    const ServoDegrees allowed_speed = timing_.speed_at(fraction);
    const ServoDegrees& accel = limits().max_accel_deg_s2;
    const LimitUsage u = measure_limits(points.front(), frames, allowed_speed, accel, frame_s);
    if (u.speed > 1.0 + 1e-9 || u.accel > 1.0 + 1e-9) {
      const double t = (u.worst_frame + 1) * T / n;
      int w = 0;
      while (w + 2 < static_cast<int>(times.size()) && times[w + 1] <= t) ++w;
      const std::string field = "trajectory.joint_waypoints[" + std::to_string(w + 1) + "]";
      const int j = u.worst_joint;
      return refuse(
          PlanFailure::kLimitExceeded,
          "trajectory.joint_waypoints[" + std::to_string(w) + "] to [" + std::to_string(w + 1) +
              "]: M" + std::to_string(j + 1) + " would need " +
              (u.speed >= u.accel ? fmt(u.speed * allowed_speed[j], 0) + " deg/s, allowed " +
                                        fmt(allowed_speed[j], 0) + " deg/s at this speed fraction"
                                  : fmt(u.accel * accel[j], 0) + " deg/s^2, allowed " +
                                        fmt(accel[j], 0) + " deg/s^2") +
              "; stretch the waypoint times or raise the speed fraction",
          field);
    }
    b.append(frames);
  }
  auto plan = b.take(timing_);
  if (!plan) return unexpected(plan.error());
  if (auto ok = check_frames(model_, *plan, "trajectory.joint_waypoints", interrupt); !ok)
    return unexpected(ok.error());
  return plan;
}

Expected<Plan, PlanError> Planner::cartesian_trajectory(const TrajectoryRequest& m, double fraction,
                                                        const ServoDegrees& start,
                                                        const PlanInterrupt& interrupt) const {
  if (m.waypoints_m.size() < 2) {
    return refuse(PlanFailure::kInvalidArgument,
                  "trajectory.waypoints: give at least 2 waypoints, got 1", "trajectory.waypoints");
  }
  const std::vector<Eigen::Vector3d>& points = m.waypoints_m;
  for (std::size_t w = 0; w < points.size(); ++w) {
    const std::string field = "trajectory.waypoints[" + std::to_string(w) + "]";
    if (auto ok = check_in_bounds(model_, points[w], field, field); !ok)
      return unexpected(ok.error());
  }
  const double step_m = m.sample_step_m == 0.0 ? kDefaultSampleStepM : m.sample_step_m;
  if (!std::isfinite(step_m) || step_m < 0.0001 - 1e-12 || step_m > 0.050 + 1e-12) {
    return refuse(PlanFailure::kInvalidArgument,
                  "trajectory.sample_step_mm = " + fmt(model::m_to_mm(m.sample_step_m), 2) +
                      " is outside 0.1..50 mm (0 = 2 mm)",
                  "trajectory.sample_step_mm");
  }
  if (!std::isfinite(m.max_speed_m_s) || m.max_speed_m_s < 0.0 ||
      (m.max_speed_m_s > 0.0 && m.max_speed_m_s < kMinGripperSpeedMS)) {
    return refuse(PlanFailure::kInvalidArgument,
                  "trajectory.max_speed_mm_s must be 0 (servo limits only) or at least " +
                      fmt(model::m_to_mm(kMinGripperSpeedMS), 0) + " mm/s",
                  "trajectory.max_speed_mm_s");
  }
  const model::Joint& roll_joint = model_.actuated_joint(model::kWristRoll);
  const double roll = m.wrist_roll_rad;
  if (!std::isfinite(roll) || roll < roll_joint.lower || roll > roll_joint.upper) {
    return refuse(PlanFailure::kInvalidArgument,
                  "trajectory.wrist_roll_deg = " + fmt(model::rad_to_deg(roll)) + " is outside " +
                      fmt(model::rad_to_deg(roll_joint.lower), 0) + ".." +
                      fmt(model::rad_to_deg(roll_joint.upper), 0) + " deg",
                  "trajectory.wrist_roll_deg");
  }
  auto q_start = model::servo_to_joints(model_, start);
  if (!q_start)
    return refuse(PlanFailure::kArmState,
                  "the arm's present command is out of range: " + q_start.error());
  double grip = (*q_start)[model::kGripper];
  if (m.gripper_servo_deg != 0.0) {
    const model::ServoRange r = model::servo_range(model_, model::kGripper);
    if (!std::isfinite(m.gripper_servo_deg) || m.gripper_servo_deg < r.low_deg ||
        m.gripper_servo_deg > r.high_deg) {
      return refuse(PlanFailure::kInvalidArgument,
                    "trajectory.gripper_servo_deg = " + fmt(m.gripper_servo_deg) +
                        " is outside M6's " + fmt(r.low_deg, 0) + ".." + fmt(r.high_deg, 0) +
                        " (0 = keep)",
                    "trajectory.gripper_servo_deg");
    }
    grip = model_.actuated_joint(model::kGripper).servo->to_joint(m.gripper_servo_deg);
  }

  std::optional<CubicSplineCurve> curve;
  try {
    curve.emplace(points);
  } catch (const std::invalid_argument& e) {
    return refuse(PlanFailure::kInvalidArgument,
                  std::string("trajectory: ") + e.what() + ": consecutive waypoints must differ",
                  "trajectory.waypoints");
  }
  // Samples: every piece divided so that no step exceeds step_m (lengths from 32 chords).
  std::vector<PathSample> samples{{points.front(), 0, 0}};
  const std::vector<double>& br = curve->breaks();
  for (int i = 0; i + 1 < static_cast<int>(br.size()); ++i) {
    double length = 0.0;
    Eigen::Vector3d prev = (*curve)(br[i]);
    for (int k = 1; k <= 32; ++k) {
      const Eigen::Vector3d p = (*curve)(br[i] + (br[i + 1] - br[i]) * k / 32.0);
      length += (p - prev).norm();
      prev = p;
    }
    const int n = std::max(1, static_cast<int>(std::ceil(length / step_m)));
    for (int k = 1; k <= n; ++k) {
      if (k == n) {
        samples.push_back({points[i + 1], i, i + 1});
      } else {
        samples.push_back({(*curve)(br[i] + (br[i + 1] - br[i]) * k / n), i});
      }
      if (samples.size() > options_.max_samples) {
        return refuse(PlanFailure::kInvalidArgument,
                      "trajectory: the path needs more than " +
                          std::to_string(options_.max_samples) + " samples of " +
                          fmt(model::m_to_mm(step_m), 1) +
                          " mm: raise sample_step_mm or shorten the path",
                      "trajectory.sample_step_mm");
      }
    }
  }
  std::vector<ServoDegrees> joint_samples;
  std::vector<Eigen::Vector3d> cart;
  JointPositions q_prev = *q_start;
  const int total = static_cast<int>(samples.size());
  for (int k = 0; k < total; ++k) {
    if (auto stop = interrupt.check()) return unexpected(*stop);
    const PathSample& s = samples[k];
    model::IkRequest req;
    req.p_WG = s.p_m;
    req.strategy = model::IkStrategy::kTopDown;
    req.wrist_roll = roll;
    req.gripper = grip;
    req.current = q_prev;
    const model::IkResult r = model::solve_ik(model_, req);
    if (!r) {
      const SampleWhere w = where_is(s, k, total);
      return refuse(failure_for(r.error().reason),
                    "trajectory: " + w.text + ": " + r.error().message, w.field);
    }
    const ServoDegrees sv = model::joints_to_servo(model_, r->q);
    if (k > 0) {
      const double jump = max_abs_diff(sv, joint_samples.back(), model::kArmJointCount);
      if (jump > kMaxSampleJumpDeg) {
        // The swing lies between two samples, so on the segment even when this one is a waypoint.
        PathSample on_segment = s;
        on_segment.waypoint = -1;
        const SampleWhere w = where_is(on_segment, k, total);
        return refuse(PlanFailure::kUnreachable,
                      "trajectory: " + w.text + ": the arm would have to swing " + fmt(jump, 0) +
                          " servo degrees between two samples (the path crosses the base axis or a "
                          "change of arm configuration); move the waypoints",
                      w.field);
      }
    }
    q_prev = r->q;
    joint_samples.push_back(sv);
    cart.push_back(s.p_m);
  }
  Builder b(start, interrupt);
  b.phase("approach");
  b.append(timing_.straight_move(start, joint_samples.front(), fraction));
  b.phase("track");
  b.append(timing_.time_path(joint_samples, fraction, &cart, m.max_speed_m_s));
  auto plan = b.take(timing_);
  if (!plan) return unexpected(plan.error());
  if (auto ok = check_frames(model_, *plan, "trajectory.waypoints", interrupt); !ok)
    return unexpected(ok.error());
  return plan;
}

}  // namespace braccio::gateway
