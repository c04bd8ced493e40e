#include "braccio/gateway/planner.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "braccio/gateway/spline.hpp"
#include "braccio/model/floor_guard.hpp"
#include "braccio/model/forward_kinematics.hpp"
#include "braccio/model/grasp_alignment.hpp"
#include "braccio/model/inverse_kinematics.hpp"
#include "braccio/model/servo_calibration.hpp"
#include "braccio/model/units.hpp"

namespace braccio::gateway {
namespace {

// Pick and place timing. The servos follow within a frame or two (their acceleration is the
// planner's), so short pauses do: settle before the gripper moves, let the squeeze build before
// lifting (the pads meet the object before the close command ends: it aims 3 mm inside), let
// the pads clear the object.
constexpr double kLineSpeedMmS = 600.0;  // cap on the gripper's speed on the vertical lines
constexpr double kSettleS = 0.02;
constexpr double kSqueezeS = 0.04;
constexpr double kReleaseS = 0.04;
// Of each servo's acceleration, the share the path's own speeding up and slowing down may use;
// the rest is for its curvature. time_path checks the frames and stretches time if needed.
constexpr double kPathAccelShare = 0.7;

using model::JointPositions;
using model::ServoDegrees;
constexpr int kN = model::kJointCount;
constexpr double kInf = std::numeric_limits<double>::infinity();

std::string fmt(double v, int digits = 1) {
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(digits);
  s << v;
  return s.str();
}

std::string fmt_mm(const Eigen::Vector3d& p_mm) {
  return "(" + fmt(p_mm.x()) + ", " + fmt(p_mm.y()) + ", " + fmt(p_mm.z()) + ") mm";
}

Unexpected<PlanError> refuse(v1::ErrorCode code, std::string message, std::string field = {}) {
  return unexpected(PlanError{code, std::move(message), std::move(field)});
}

v1::ErrorCode code_for(model::IkFailureReason r) {
  switch (r) {
    case model::IkFailureReason::kNonFiniteInput:
      return v1::INVALID_ARGUMENT;
    case model::IkFailureReason::kOutsideWorkspace:
      return v1::OUTSIDE_WORKSPACE;
    case model::IkFailureReason::kBelowFloor:
      return v1::BELOW_FLOOR;
    case model::IkFailureReason::kBeyondReach:
    case model::IkFailureReason::kJointLimit:
      break;
  }
  return v1::UNREACHABLE;
}

ServoDegrees lerp(const ServoDegrees& a, const ServoDegrees& b, double s) {
  ServoDegrees out{};
  for (int i = 0; i < kN; ++i) out[i] = a[i] + s * (b[i] - a[i]);
  return out;
}

double max_abs_diff(const ServoDegrees& a, const ServoDegrees& b, int count = kN) {
  double m = 0.0;
  for (int i = 0; i < count; ++i) m = std::max(m, std::abs(a[i] - b[i]));
  return m;
}

Expected<Eigen::Vector3d, PlanError> point_mm(const v1::PointMm& p, bool present,
                                              const std::string& field) {
  if (!present) {
    return refuse(v1::INVALID_ARGUMENT, field + " is missing: give x_mm, y_mm and z_mm", field);
  }
  const double v[3] = {p.x_mm(), p.y_mm(), p.z_mm()};
  const char* names[3] = {".x_mm", ".y_mm", ".z_mm"};
  for (int i = 0; i < 3; ++i) {
    if (!std::isfinite(v[i])) {
      return refuse(v1::INVALID_ARGUMENT,
                    field + names[i] + " is " + (std::isnan(v[i]) ? "NaN" : "infinite") +
                        ": give a finite position in millimetres",
                    field + names[i]);
    }
  }
  return Eigen::Vector3d(v[0], v[1], v[2]);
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
  void hold(double seconds, double frame_s) {
    const int n = static_cast<int>(std::lround(seconds / frame_s));
    for (int i = 0; i < n; ++i) plan_.frames.push_back(now_);
  }
  const ServoDegrees& now() const { return now_; }
  int frame_count() const { return static_cast<int>(plan_.frames.size()); }
  Plan& plan() { return plan_; }
  Plan take(double frame_s) {
    plan_.frame_s = frame_s;
    plan_.end = now_;
    if (plan_.phases.empty()) plan_.phases.push_back({"move", 0});
    return std::move(plan_);
  }

 private:
  ServoDegrees now_;
  Plan plan_;
};

// Checks every frame against the floor guard; the message names the phase and the time.
Expected<bool, PlanError> check_frames(const model::ArmModel& model, const Plan& plan,
                                       const std::string& field) {
  for (std::size_t k = 0; k < plan.frames.size(); ++k) {
    auto q = model::servo_to_joints(model, plan.frames[k]);
    if (!q) {
      return refuse(v1::UNREACHABLE,
                    "phase '" + plan.phases[plan.phase_at(static_cast<int>(k))].name + "' at t = " +
                        fmt(static_cast<double>(k) * plan.frame_s, 2) + " s: " + q.error(),
                    field);
    }
    if (auto v = model::check_floor(model, *q)) {
      return refuse(v1::BELOW_FLOOR,
                    "phase '" + plan.phases[plan.phase_at(static_cast<int>(k))].name + "' at t = " +
                        fmt(static_cast<double>(k) * plan.frame_s, 2) + " s: " + v->message,
                    field);
    }
  }
  return true;
}

// A clamped cubic spline y(t) (zero slope at both ends) through (t_i, y_i), t increasing.
class ClampedSpline {
 public:
  ClampedSpline(std::vector<double> t, std::vector<double> y) : t_(std::move(t)), y_(std::move(y)) {
    const std::size_t n = t_.size();
    m_.assign(n, 0.0);
    if (n < 2) return;
    // Tridiagonal system for the second derivatives (Thomas algorithm).
    std::vector<double> a(n), b(n), c(n), d(n);
    for (std::size_t i = 0; i < n; ++i) {
      const double h0 = i > 0 ? t_[i] - t_[i - 1] : 0.0;
      const double h1 = i + 1 < n ? t_[i + 1] - t_[i] : 0.0;
      const double s0 = i > 0 ? (y_[i] - y_[i - 1]) / h0 : 0.0;  // clamped: slope 0 outside
      const double s1 = i + 1 < n ? (y_[i + 1] - y_[i]) / h1 : 0.0;
      a[i] = h0;
      b[i] = 2.0 * (h0 + h1);
      c[i] = h1;
      d[i] = 6.0 * (s1 - s0);
    }
    for (std::size_t i = 1; i < n; ++i) {
      const double w = a[i] / b[i - 1];
      b[i] -= w * c[i - 1];
      d[i] -= w * d[i - 1];
    }
    m_[n - 1] = d[n - 1] / b[n - 1];
    for (std::size_t i = n - 1; i-- > 0;) m_[i] = (d[i] - c[i] * m_[i + 1]) / b[i];
  }
  double operator()(double t) const {
    std::size_t i = 0;
    while (i + 2 < t_.size() && t_[i + 1] <= t) ++i;
    const double h = t_[i + 1] - t_[i];
    const double a = (t_[i + 1] - t) / h;
    const double b = (t - t_[i]) / h;
    return a * y_[i] + b * y_[i + 1] +
           ((a * a * a - a) * m_[i] + (b * b * b - b) * m_[i + 1]) * (h * h / 6.0);
  }

 private:
  std::vector<double> t_, y_, m_;
};

}  // namespace

int Plan::phase_at(int frame) const {
  int i = 0;
  while (i + 1 < static_cast<int>(phases.size()) && phases[i + 1].first_frame <= frame) ++i;
  return i;
}

LimitUsage measure_limits(const ServoDegrees& start, const std::vector<ServoDegrees>& frames,
                          const ServoDegrees& speed_deg_s, const ServoDegrees& accel_deg_s2,
                          double frame_s) {
  LimitUsage u;
  ServoDegrees prev = start;
  ServoDegrees v_prev{};
  auto account = [&](const ServoDegrees& v, int frame) {
    for (int i = 0; i < kN; ++i) {
      const double rs = std::abs(v[i]) / speed_deg_s[i];
      const double ra = std::abs(v[i] - v_prev[i]) / frame_s / accel_deg_s2[i];
      if (rs > u.speed) u.speed = rs;
      if (ra > u.accel) u.accel = ra;
      if (std::max(rs, ra) >= std::max(u.speed, u.accel)) {
        u.worst_joint = i;
        u.worst_frame = frame;
      }
    }
    v_prev = v;
  };
  for (std::size_t k = 0; k < frames.size(); ++k) {
    ServoDegrees v{};
    for (int i = 0; i < kN; ++i) v[i] = (frames[k][i] - prev[i]) / frame_s;
    account(v, static_cast<int>(k));
    prev = frames[k];
  }
  account(ServoDegrees{}, static_cast<int>(frames.size()));  // back to rest
  return u;
}

Planner::Planner(const model::ArmModel& model, Options options) : model_(model), options_(options) {
  for (int i = 0; i < kN; ++i) {
    const model::Joint& j = model_.actuated_joint(i);
    const double per_degree = std::abs(j.servo ? j.servo->unit_per_degree : model::deg_to_rad(1.0));
    limits_.max_speed_deg_s[i] = j.velocity / per_degree;
    // The config's acceleration is a policy (gentler motion), never more than the servo can
    // (<braccio:servo acceleration> in the URDF).
    const double servo_accel_deg_s2 =
        j.servo ? j.servo->max_acceleration / per_degree : options_.accel_deg_s2;
    limits_.max_accel_deg_s2[i] = options_.accel_deg_s2 > 0.0
                                      ? std::min(options_.accel_deg_s2, servo_accel_deg_s2)
                                      : servo_accel_deg_s2;
  }
}

ServoDegrees Planner::speed_at(double fraction) const {
  ServoDegrees v{};
  for (int i = 0; i < kN; ++i) v[i] = limits_.max_speed_deg_s[i] * fraction;
  return v;
}

Expected<double, PlanError> Planner::speed_fraction(double requested,
                                                    const std::string& field) const {
  if (requested == 0.0) return options_.default_speed_fraction;
  if (!std::isfinite(requested) || requested < 0.0 || requested > 1.0) {
    return refuse(
        v1::INVALID_ARGUMENT,
        field + " = " + fmt(requested, 3) +
            " is not a fraction of the servos' rated speed: give (0, 1], or 0 for the default " +
            fmt(options_.default_speed_fraction, 2),
        field);
  }
  return requested;
}

std::vector<ServoDegrees> Planner::straight_move(const ServoDegrees& from, const ServoDegrees& to,
                                                 double fraction) const {
  const ServoDegrees v = speed_at(fraction);
  double vn = kInf, an = kInf;
  for (int i = 0; i < kN; ++i) {
    const double d = std::abs(to[i] - from[i]);
    if (d < 1e-9) continue;
    vn = std::min(vn, v[i] / d);
    an = std::min(an, limits_.max_accel_deg_s2[i] / d);
  }
  if (!std::isfinite(vn)) return {};
  const bool triangular = vn * vn / an >= 1.0;
  const double T = triangular ? 2.0 / std::sqrt(an) : 1.0 / vn + vn / an;
  auto s_of = [&](double t) {
    if (t <= 0.0) return 0.0;
    if (t >= T) return 1.0;
    if (triangular) return t < T / 2 ? 0.5 * an * t * t : 1.0 - 0.5 * an * (T - t) * (T - t);
    const double ta = vn / an;
    if (t < ta) return 0.5 * an * t * t;
    if (t < T - ta) return 0.5 * an * ta * ta + vn * (t - ta);
    return 1.0 - 0.5 * an * (T - t) * (T - t);
  };
  const double dt = options_.frame_s;
  double c = 1.0;
  std::vector<ServoDegrees> frames;
  for (int iteration = 0; iteration < 12; ++iteration) {
    const int n = std::max(1, static_cast<int>(std::ceil(c * T / dt - 1e-9)));
    const double sigma = n * dt / T;  // time stretch
    frames.clear();
    for (int k = 1; k <= n; ++k)
      frames.push_back(k == n ? to : lerp(from, to, s_of(k * dt / sigma)));
    const LimitUsage u = measure_limits(from, frames, v, limits_.max_accel_deg_s2, dt);
    const double need = std::max(u.speed, std::sqrt(u.accel));
    if (need <= 1.0 + 1e-9) break;
    c = sigma * need * 1.01;
  }
  return frames;
}

std::vector<ServoDegrees> Planner::time_path(const std::vector<ServoDegrees>& q, double fraction,
                                             const std::vector<Eigen::Vector3d>* cart,
                                             double max_speed_mm_s) const {
  const int N = static_cast<int>(q.size()) - 1;
  if (N < 1) return {};
  if (N == 1 && !(cart && max_speed_mm_s > 0.0)) return straight_move(q[0], q[1], fraction);
  const ServoDegrees v = speed_at(fraction);
  const ServoDegrees& a = limits_.max_accel_deg_s2;
  constexpr double kBig = 1e9;
  // Path parameter s in [0, N], one unit per segment; sd = ds/dt at the nodes.
  std::vector<double> rate(N, kBig), acc(N, kBig), sd(N + 1, kBig);
  for (int k = 0; k < N; ++k) {
    for (int i = 0; i < kN; ++i) {
      const double d = std::abs(q[k + 1][i] - q[k][i]);
      if (d < 1e-12) continue;
      rate[k] = std::min(rate[k], v[i] / d);
      acc[k] = std::min(acc[k], kPathAccelShare * a[i] / d);  // the path's own accel
    }
    if (cart && max_speed_mm_s > 0.0) {
      const double len = ((*cart)[k + 1] - (*cart)[k]).norm();
      if (len > 1e-12) rate[k] = std::min(rate[k], max_speed_mm_s / len);
    }
  }
  sd[0] = sd[N] = 0.0;
  for (int k = 1; k < N; ++k) {
    sd[k] = std::min(rate[k - 1], rate[k]);
    for (int i = 0; i < kN; ++i) {  // the other half for the path's curvature
      const double c = std::abs((q[k + 1][i] - q[k][i]) - (q[k][i] - q[k - 1][i]));
      if (c > 1e-12) sd[k] = std::min(sd[k], std::sqrt((1.0 - kPathAccelShare) * a[i] / c));
    }
  }
  for (int k = 0; k < N; ++k)
    sd[k + 1] = std::min(sd[k + 1], std::sqrt(sd[k] * sd[k] + 2.0 * acc[k]));
  for (int k = N; k-- > 0;)
    sd[k] = std::min(sd[k], std::sqrt(sd[k + 1] * sd[k + 1] + 2.0 * acc[k]));
  std::vector<double> seg_t(N), node_t(N + 1, 0.0);
  for (int k = 0; k < N; ++k) {
    const double sum = sd[k] + sd[k + 1];
    seg_t[k] = sum > 0.0 ? 2.0 / sum : 2.0 / std::sqrt(acc[k]);
    node_t[k + 1] = node_t[k] + seg_t[k];
  }
  const double T = node_t[N];
  const double dt = options_.frame_s;
  double c = 1.0;
  std::vector<ServoDegrees> frames;
  for (int iteration = 0; iteration < 12; ++iteration) {
    const int n = std::max(1, static_cast<int>(std::ceil(c * T / dt - 1e-9)));
    const double sigma = n * dt / T;
    frames.clear();
    int k = 0;
    for (int j = 1; j <= n; ++j) {
      if (j == n) {
        frames.push_back(q[N]);
        break;
      }
      const double t = j * dt / sigma;  // in the unstretched clock
      while (k + 1 < N && node_t[k + 1] <= t) ++k;
      const double tau = std::clamp(t - node_t[k], 0.0, seg_t[k]);
      const double acc_s = (sd[k + 1] - sd[k]) / seg_t[k];
      const double u = std::clamp(sd[k] * tau + 0.5 * acc_s * tau * tau, 0.0, 1.0);
      frames.push_back(lerp(q[k], q[k + 1], u));
    }
    const LimitUsage use = measure_limits(q[0], frames, v, a, dt);
    const double need = std::max(use.speed, std::sqrt(use.accel));
    if (need <= 1.0 + 1e-9) break;
    c = sigma * need * 1.01;
  }
  return frames;
}

Expected<Plan, PlanError> Planner::plan(const v1::JobSpec& spec, const ServoDegrees& start,
                                        std::optional<double> object_yaw_rad) const {
  switch (spec.kind_case()) {
    case v1::JobSpec::kPickPlace:
      return pick_place(spec.pick_place(), start, object_yaw_rad);
    case v1::JobSpec::kTrajectory:
      return trajectory(spec.trajectory(), start);
    case v1::JobSpec::kJointMove:
      return joint_move(spec.joint_move(), start);
    case v1::JobSpec::kHome:
      return home(spec.home(), start);
    case v1::JobSpec::kGripper:
      return gripper(spec.gripper(), start);
    case v1::JobSpec::KIND_NOT_SET:
      break;
  }
  return refuse(v1::INVALID_ARGUMENT,
                "the job has no kind: set one of pick_place, trajectory, joint_move, home, gripper",
                "spec");
}

Expected<Plan, PlanError> Planner::joint_move(const v1::JointMove& m,
                                              const ServoDegrees& start) const {
  auto f = speed_fraction(m.speed_fraction(), "joint_move.speed_fraction");
  if (!f) return unexpected(f.error());
  if (m.servo_deg_size() != kN) {
    return refuse(v1::INVALID_ARGUMENT,
                  "joint_move.servo_deg: expected 6 servo angles M1..M6, got " +
                      std::to_string(m.servo_deg_size()),
                  "joint_move.servo_deg");
  }
  ServoDegrees target{};
  for (int i = 0; i < kN; ++i) target[i] = m.servo_deg(i);
  auto q = model::servo_to_joints(model_, target);
  if (!q)
    return refuse(v1::INVALID_ARGUMENT, "joint_move.servo_deg: " + q.error(),
                  "joint_move.servo_deg");
  if (auto v = model::check_floor(model_, *q)) {
    return refuse(v1::BELOW_FLOOR, "joint_move.servo_deg: " + v->message, "joint_move.servo_deg");
  }
  Builder b(start);
  b.phase("move");
  b.append(straight_move(start, target, *f));
  Plan plan = b.take(options_.frame_s);
  if (auto ok = check_frames(model_, plan, "joint_move.servo_deg"); !ok)
    return unexpected(ok.error());
  return plan;
}

Expected<Plan, PlanError> Planner::home(const v1::Home& m, const ServoDegrees& start) const {
  auto f = speed_fraction(m.speed_fraction(), "home.speed_fraction");
  if (!f) return unexpected(f.error());
  const ServoDegrees target = model::joints_to_servo(model_, model_.home());
  Builder b(start);
  b.phase("home");
  b.append(straight_move(start, target, *f));
  Plan plan = b.take(options_.frame_s);
  if (auto ok = check_frames(model_, plan, "home"); !ok) return unexpected(ok.error());
  return plan;
}

Expected<Plan, PlanError> Planner::gripper(const v1::Gripper& m, const ServoDegrees& start) const {
  auto f = speed_fraction(m.speed_fraction(), "gripper.speed_fraction");
  if (!f) return unexpected(f.error());
  const model::Joint& g = model_.actuated_joint(model::kGripper);
  const double max_mm = 2.0 * model::m_to_mm(g.upper);
  if (!std::isfinite(m.opening_mm()) || m.opening_mm() < 0.0 || m.opening_mm() > max_mm + 1e-9) {
    return refuse(v1::INVALID_ARGUMENT,
                  "gripper.opening_mm = " + fmt(m.opening_mm()) + " is outside 0..." +
                      fmt(max_mm, 0) + " mm (between the pads, 0 closed)",
                  "gripper.opening_mm");
  }
  ServoDegrees target = start;
  target[model::kGripper] = g.servo->to_servo(model::mm_to_m(m.opening_mm() / 2.0));
  Builder b(start);
  b.phase(m.opening_mm() > 0.0 ? "open" : "close");
  b.append(straight_move(start, target, *f));
  return b.take(options_.frame_s);
}

Expected<Plan, PlanError> Planner::pick_place(const v1::PickPlace& m, const ServoDegrees& start,
                                              std::optional<double> object_yaw_rad) const {
  auto pick = point_mm(m.pick(), m.has_pick(), "pick_place.pick");
  if (!pick) return unexpected(pick.error());
  auto place = point_mm(m.place(), m.has_place(), "pick_place.place");
  if (!place) return unexpected(place.error());
  auto f = speed_fraction(m.speed_fraction(), "pick_place.speed_fraction");
  if (!f) return unexpected(f.error());
  const double approach_mm = m.approach_height_mm() == 0.0 ? 60.0 : m.approach_height_mm();
  if (!std::isfinite(approach_mm) || approach_mm < 10.0 || approach_mm > 200.0) {
    return refuse(v1::INVALID_ARGUMENT,
                  "pick_place.approach_height_mm = " + fmt(m.approach_height_mm()) +
                      " is outside 10..200 mm (0 for the default 60)",
                  "pick_place.approach_height_mm");
  }
  const model::Joint& g = model_.actuated_joint(model::kGripper);
  double grip_m = 0.0;
  if (m.grip_servo_deg() != 0.0) {
    const model::ServoRange r = model::servo_range(model_, model::kGripper);
    if (!std::isfinite(m.grip_servo_deg()) || m.grip_servo_deg() < r.low_deg ||
        m.grip_servo_deg() > r.high_deg) {
      return refuse(v1::INVALID_ARGUMENT,
                    "pick_place.grip_servo_deg = " + fmt(m.grip_servo_deg()) + " is outside M6's " +
                        fmt(r.low_deg, 0) + ".." + fmt(r.high_deg, 0) + " (0 = fully closed)",
                    "pick_place.grip_servo_deg");
    }
    grip_m = g.servo->to_joint(m.grip_servo_deg());
  }
  const v1::ObjectKind kind = m.object();
  // The Braccio kit's objects: the 40 mm ball and the 30 mm box (0: unknown).
  const double object_mm = kind == v1::OBJECT_KIND_BALL  ? 40.0
                           : kind == v1::OBJECT_KIND_BOX ? 30.0
                                                         : 0.0;
  const double width_mm = m.open_width_mm() != 0.0 ? m.open_width_mm()
                          : object_mm > 0.0        ? object_mm + 24.0
                                                   : 2.0 * model::m_to_mm(g.upper);
  if (m.grip_servo_deg() == 0.0 && object_mm > 0.0) {
    // Close to just inside the object rather than all the way: the servo stalls on it all the
    // same (3 mm per pad is past its proportional band, so it squeezes with its full force),
    // and the pads get there and back sooner.
    grip_m = std::max(0.0, model::mm_to_m(object_mm / 2.0 - 3.0));
  }
  if (!std::isfinite(width_mm) || width_mm <= 0.0 ||
      width_mm > 2.0 * model::m_to_mm(g.upper) + 1e-9) {
    return refuse(v1::INVALID_ARGUMENT,
                  "pick_place.open_width_mm = " + fmt(m.open_width_mm()) + " is outside 0..." +
                      fmt(2.0 * model::m_to_mm(g.upper), 0) + " mm",
                  "pick_place.open_width_mm");
  }
  const double open_m = std::min(model::mm_to_m(width_mm / 2.0), g.upper);
  std::optional<double> yaw;
  if (m.has_object_yaw_deg()) {
    if (!std::isfinite(m.object_yaw_deg())) {
      return refuse(v1::INVALID_ARGUMENT, "pick_place.object_yaw_deg is not finite",
                    "pick_place.object_yaw_deg");
    }
    yaw = model::deg_to_rad(m.object_yaw_deg());
  } else if (kind == v1::OBJECT_KIND_BOX) {
    yaw = object_yaw_rad;
  }

  const Eigen::Vector3d p_pick = *pick * 1e-3, p_place = *place * 1e-3;
  const Eigen::Vector3d up(0, 0, approach_mm * 1e-3);
  const double frame_s = options_.frame_s;
  // The vertical lines near the objects: the servos' speed bounds them before this does.
  const double line_speed_mm_s = kLineSpeedMmS * *f;

  JointPositions q_now;
  if (auto q0 = model::servo_to_joints(model_, start)) {
    q_now = *q0;
  } else {
    return refuse(v1::BACKEND_FAULT, "the arm's present command is out of range: " + q0.error());
  }

  // The approach angle the hand keeps from above the pick to the place, so a held object is put
  // down with the attitude it was picked up with (set below; empty: top_down at every point).
  std::optional<double> held_approach;
  auto solve = [&](const Eigen::Vector3d& p, double roll, double grip, const std::string& what,
                   const std::string& field) -> Expected<JointPositions, PlanError> {
    model::IkRequest req;
    req.p_WG = p;
    req.wrist_roll = roll;
    req.gripper = grip;
    req.current = q_now;
    if (held_approach) {
      req.strategy = model::IkStrategy::kGivenApproach;
      req.approach_angle = *held_approach;
      if (const model::IkResult at = model::solve_ik(model_, req)) return at->q;
    }
    req.strategy = model::IkStrategy::kTopDown;  // no pose at that angle here: the nearest to down
    const model::IkResult r = model::solve_ik(model_, req);
    if (!r) {
      return refuse(code_for(r.error().reason),
                    what + " " + fmt_mm(p * 1e3) + ": " + r.error().message, field);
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
    } else if (kind != v1::OBJECT_KIND_BALL) {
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

  Builder b(start);
  auto servo = [&](const JointPositions& q) { return model::joints_to_servo(model_, q); };
  // A straight vertical line of the gripper centre, IK every 2 mm.
  auto line = [&](const Eigen::Vector3d& from, const Eigen::Vector3d& to, double grip,
                  const std::string& what, const std::string& field) -> Expected<bool, PlanError> {
    const int n = std::max(1, static_cast<int>(std::ceil((to - from).norm() / 0.002)));
    std::vector<ServoDegrees> samples{b.now()};
    std::vector<Eigen::Vector3d> cart{from * 1e3};
    for (int k = 1; k <= n; ++k) {
      const Eigen::Vector3d p = from + (to - from) * (static_cast<double>(k) / n);
      auto q = solve(p, roll, grip, what, field);
      if (!q) return unexpected(q.error());
      q_now = *q;
      samples.push_back(servo(*q));
      cart.push_back(p * 1e3);
    }
    b.append(time_path(samples, *f, &cart, line_speed_mm_s));
    return true;
  };
  auto move_to = [&](const JointPositions& q) {
    b.append(straight_move(b.now(), servo(q), *f));
    q_now = q;
  };
  auto grip_to = [&](double finger_m, double hold_s) {
    ServoDegrees t = b.now();
    t[model::kGripper] = g.servo->to_servo(finger_m);
    b.append(straight_move(b.now(), t, *f));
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

  Plan plan = b.take(frame_s);
  GraspCheck check;
  check.held_from = held_from;
  check.held_until = held_until;
  check.p_pick_m = p_pick;
  check.object_hint = kind == v1::OBJECT_KIND_BALL  ? "ball"
                      : kind == v1::OBJECT_KIND_BOX ? "box"
                                                    : "";
  plan.grasp = check;
  plan.warnings = std::move(warnings);
  if (auto ok = check_frames(model_, plan, "pick_place"); !ok) return unexpected(ok.error());
  return plan;
}

Expected<Plan, PlanError> Planner::trajectory(const v1::Trajectory& m,
                                              const ServoDegrees& start) const {
  auto f = speed_fraction(m.speed_fraction(), "trajectory.speed_fraction");
  if (!f) return unexpected(f.error());
  const bool cartesian = m.waypoints_size() > 0;
  const bool joint = m.joint_waypoints_size() > 0;
  if (cartesian == joint) {
    return refuse(
        v1::INVALID_ARGUMENT,
        cartesian ? "trajectory: give waypoints or joint_waypoints, not both"
                  : "trajectory: no waypoints: give at least 2 waypoints (mm) or joint_waypoints",
        "trajectory.waypoints");
  }
  const std::size_t count =
      static_cast<std::size_t>(cartesian ? m.waypoints_size() : m.joint_waypoints_size());
  if (count > options_.max_waypoints) {
    return refuse(v1::INVALID_ARGUMENT,
                  "trajectory: " + std::to_string(count) + " waypoints exceed the limit of " +
                      std::to_string(options_.max_waypoints),
                  cartesian ? "trajectory.waypoints" : "trajectory.joint_waypoints");
  }
  const double frame_s = options_.frame_s;
  Builder b(start);

  if (joint) {
    std::vector<double> times;
    std::vector<ServoDegrees> points;
    for (int w = 0; w < m.joint_waypoints_size(); ++w) {
      const v1::JointWaypoint& jw = m.joint_waypoints(w);
      const std::string field = "trajectory.joint_waypoints[" + std::to_string(w) + "]";
      if (jw.servo_deg_size() != kN) {
        return refuse(v1::INVALID_ARGUMENT,
                      field + ".servo_deg: expected 6 servo angles M1..M6, got " +
                          std::to_string(jw.servo_deg_size()),
                      field);
      }
      ServoDegrees s{};
      for (int i = 0; i < kN; ++i) s[i] = jw.servo_deg(i);
      auto q = model::servo_to_joints(model_, s);
      if (!q) return refuse(v1::INVALID_ARGUMENT, field + ": " + q.error(), field);
      if (auto v = model::check_floor(model_, *q))
        return refuse(v1::BELOW_FLOOR, field + ": " + v->message, field);
      if (!std::isfinite(jw.time_s()) || jw.time_s() < 0.0 ||
          (w > 0 && jw.time_s() <= times.back())) {
        return refuse(
            v1::INVALID_ARGUMENT,
            field + ".time_s = " + fmt(jw.time_s(), 3) +
                ": times must be finite, >= 0 and increasing" +
                (w > 0 ? " (the previous is " + fmt(times.back(), 3) + " s)" : std::string()),
            field + ".time_s");
      }
      times.push_back(jw.time_s());
      points.push_back(s);
    }
    b.phase("approach");
    b.append(straight_move(start, points.front(), *f));
    if (points.size() >= 2) {
      b.phase("track");
      const double t0 = times.front();
      for (double& t : times) t -= t0;
      const double T = times.back();
      const int n = std::max(1, static_cast<int>(std::lround(T / frame_s)));
      std::vector<ClampedSpline> splines;
      for (int i = 0; i < kN; ++i) {
        std::vector<double> y;
        for (const ServoDegrees& p : points) y.push_back(p[i]);
        splines.emplace_back(times, y);
      }
      std::vector<ServoDegrees> frames;
      for (int k = 1; k <= n; ++k) {
        const double t = T * k / n;
        ServoDegrees s{};
        for (int i = 0; i < kN; ++i) s[i] = k == n ? points.back()[i] : splines[i](t);
        frames.push_back(s);
      }
      ServoDegrees full_speed = speed_at(1.0);
      const LimitUsage u =
          measure_limits(points.front(), frames, full_speed, limits_.max_accel_deg_s2, frame_s);
      if (u.speed > 1.0 + 1e-9 || u.accel > 1.0 + 1e-9) {
        const double t = (u.worst_frame + 1) * T / n;
        int w = 0;
        while (w + 2 < static_cast<int>(times.size()) && times[w + 1] <= t) ++w;
        const std::string field = "trajectory.joint_waypoints[" + std::to_string(w + 1) + "]";
        const int j = u.worst_joint;
        return refuse(
            v1::LIMIT_EXCEEDED,
            "trajectory.joint_waypoints[" + std::to_string(w) + "] to [" + std::to_string(w + 1) +
                "]: M" + std::to_string(j + 1) + " would need " +
                (u.speed >= u.accel
                     ? fmt(u.speed * full_speed[j], 0) + " deg/s, allowed " +
                           fmt(full_speed[j], 0) + " deg/s"
                     : fmt(u.accel * limits_.max_accel_deg_s2[j], 0) + " deg/s^2, allowed " +
                           fmt(limits_.max_accel_deg_s2[j], 0) + " deg/s^2") +
                "; stretch the waypoint times",
            field);
      }
      b.append(frames);
    }
    Plan plan = b.take(frame_s);
    if (auto ok = check_frames(model_, plan, "trajectory.joint_waypoints"); !ok)
      return unexpected(ok.error());
    return plan;
  }

  // Cartesian.
  if (count < 2) {
    return refuse(v1::INVALID_ARGUMENT, "trajectory.waypoints: give at least 2 waypoints, got 1",
                  "trajectory.waypoints");
  }
  std::vector<Eigen::Vector3d> points_mm;
  for (int w = 0; w < m.waypoints_size(); ++w) {
    auto p = point_mm(m.waypoints(w), true, "trajectory.waypoints[" + std::to_string(w) + "]");
    if (!p) return unexpected(p.error());
    points_mm.push_back(*p);
  }
  const double step_mm = m.sample_step_mm() == 0.0 ? 2.0 : m.sample_step_mm();
  if (!std::isfinite(step_mm) || step_mm < 0.1 || step_mm > 50.0) {
    return refuse(v1::INVALID_ARGUMENT,
                  "trajectory.sample_step_mm = " + fmt(m.sample_step_mm(), 2) +
                      " is outside 0.1..50 mm (0 = 2 mm)",
                  "trajectory.sample_step_mm");
  }
  if (!std::isfinite(m.max_speed_mm_s()) || m.max_speed_mm_s() < 0.0) {
    return refuse(v1::INVALID_ARGUMENT,
                  "trajectory.max_speed_mm_s must be >= 0 (0 = servo limits only)",
                  "trajectory.max_speed_mm_s");
  }
  const model::Joint& roll_joint = model_.actuated_joint(model::kWristRoll);
  const double roll = model::deg_to_rad(m.wrist_roll_deg());
  if (!std::isfinite(roll) || roll < roll_joint.lower || roll > roll_joint.upper) {
    return refuse(v1::INVALID_ARGUMENT,
                  "trajectory.wrist_roll_deg = " + fmt(m.wrist_roll_deg()) + " is outside " +
                      fmt(model::rad_to_deg(roll_joint.lower), 0) + ".." +
                      fmt(model::rad_to_deg(roll_joint.upper), 0) + " deg",
                  "trajectory.wrist_roll_deg");
  }
  auto q_start = model::servo_to_joints(model_, start);
  if (!q_start)
    return refuse(v1::BACKEND_FAULT,
                  "the arm's present command is out of range: " + q_start.error());
  double grip = (*q_start)[model::kGripper];
  if (m.gripper_servo_deg() != 0.0) {
    const model::ServoRange r = model::servo_range(model_, model::kGripper);
    if (!std::isfinite(m.gripper_servo_deg()) || m.gripper_servo_deg() < r.low_deg ||
        m.gripper_servo_deg() > r.high_deg) {
      return refuse(v1::INVALID_ARGUMENT,
                    "trajectory.gripper_servo_deg = " + fmt(m.gripper_servo_deg()) +
                        " is outside M6's " + fmt(r.low_deg, 0) + ".." + fmt(r.high_deg, 0) +
                        " (0 = keep)",
                    "trajectory.gripper_servo_deg");
    }
    grip = model_.actuated_joint(model::kGripper).servo->to_joint(m.gripper_servo_deg());
  }

  std::optional<CubicSplineCurve> curve;
  try {
    curve.emplace(points_mm);
  } catch (const std::invalid_argument& e) {
    return refuse(v1::INVALID_ARGUMENT,
                  std::string("trajectory: ") + e.what() + ": consecutive waypoints must differ",
                  "trajectory.waypoints");
  }
  // Samples: every piece divided so that no step exceeds step_mm (lengths from 32 chords).
  struct Sample {
    Eigen::Vector3d p_mm;
    int piece;
  };
  std::vector<Sample> samples{{points_mm.front(), 0}};
  const std::vector<double>& br = curve->breaks();
  for (int i = 0; i + 1 < static_cast<int>(br.size()); ++i) {
    double length = 0.0;
    Eigen::Vector3d prev = (*curve)(br[i]);
    for (int k = 1; k <= 32; ++k) {
      const Eigen::Vector3d p = (*curve)(br[i] + (br[i + 1] - br[i]) * k / 32.0);
      length += (p - prev).norm();
      prev = p;
    }
    const int n = std::max(1, static_cast<int>(std::ceil(length / step_mm)));
    for (int k = 1; k <= n; ++k) {
      samples.push_back(
          {k == n ? points_mm[i + 1] : (*curve)(br[i] + (br[i + 1] - br[i]) * k / n), i});
      if (samples.size() > options_.max_samples) {
        return refuse(v1::INVALID_ARGUMENT,
                      "trajectory: the path needs more than " +
                          std::to_string(options_.max_samples) + " samples of " + fmt(step_mm, 1) +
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
    const Sample& s = samples[k];
    const std::string where = "sample " + std::to_string(k) + " of " + std::to_string(total) +
                              " at " + fmt_mm(s.p_mm) + " (between waypoints[" +
                              std::to_string(s.piece) + "] and waypoints[" +
                              std::to_string(s.piece + 1) + "])";
    const std::string field =
        "trajectory.waypoints[" + std::to_string(s.piece + (k > 0 ? 1 : 0)) + "]";
    model::IkRequest req;
    req.p_WG = s.p_mm * 1e-3;
    req.strategy = model::IkStrategy::kTopDown;
    req.wrist_roll = roll;
    req.gripper = grip;
    req.current = q_prev;
    const model::IkResult r = model::solve_ik(model_, req);
    if (!r)
      return refuse(code_for(r.error().reason), "trajectory: " + where + ": " + r.error().message,
                    field);
    const ServoDegrees sv = model::joints_to_servo(model_, r->q);
    if (k > 0) {
      const double jump = max_abs_diff(sv, joint_samples.back(), model::kArmJointCount);
      if (jump > 45.0) {
        return refuse(v1::UNREACHABLE,
                      "trajectory: " + where + ": the arm would have to swing " + fmt(jump, 0) +
                          " servo degrees between two samples (the path crosses the base axis or a "
                          "change of arm configuration); move the waypoints",
                      field);
      }
    }
    q_prev = r->q;
    joint_samples.push_back(sv);
    cart.push_back(s.p_mm);
  }
  b.phase("approach");
  b.append(straight_move(start, joint_samples.front(), *f));
  b.phase("track");
  b.append(time_path(joint_samples, *f, &cart, m.max_speed_mm_s()));
  Plan plan = b.take(frame_s);
  if (auto ok = check_frames(model_, plan, "trajectory.waypoints"); !ok)
    return unexpected(ok.error());
  return plan;
}

}  // namespace braccio::gateway
