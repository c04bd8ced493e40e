#include "braccio/planning/motion_timing.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>

#include "braccio/model/units.hpp"

namespace braccio::gateway {
namespace {

using model::ServoDegrees;
constexpr int kN = model::kJointCount;
constexpr double kInf = std::numeric_limits<double>::infinity();
// Of each servo's acceleration, the share the path's own speeding up and slowing down may use;
// the rest is for its curvature. time_path checks the frames and stretches time if needed.
constexpr double kPathAccelShare = 0.7;

/// Never seen: the stretching did not bring a motion within the limits; refused rather than
/// played too fast.
Unexpected<PlanError> unfitted() {
  return unexpected(PlanError{PlanFailure::kLimitExceeded,
                              "the motion could not be timed within the servos' speed and "
                              "acceleration (a gateway bug: please report the job)",
                              {}});
}

ServoDegrees lerp(const ServoDegrees& a, const ServoDegrees& b, double s) {
  ServoDegrees out{};
  for (int i = 0; i < kN; ++i) out[i] = a[i] + s * (b[i] - a[i]);
  return out;
}

// Samples a motion of nominal duration T at the servo frame rate, stretching time until its
// frames fit `speed` and the acceleration limit. sample(n, sigma, frames) writes the n frames,
// frame k at k * dt / sigma on the unstretched clock; the last must be the motion's end.
template <class Sample>
TimedFrames stretch_to_fit(const MotionTiming& timing, const ServoDegrees& start, double T,
                           const ServoDegrees& speed, Sample sample) {
  const double dt = timing.servo_frame_s();
  double c = 1.0;
  std::vector<ServoDegrees> frames;
  for (int iteration = 0; iteration < 12; ++iteration) {
    const double count = std::ceil(c * T / dt - 1e-9);  // NaN or huge: refused, never cast
    if (auto ok = timing.check_frame_count(count); !ok) return unexpected(ok.error());
    const int n = std::max(1, static_cast<int>(count));
    const double sigma = n * dt / T;  // time stretch
    frames.clear();
    sample(n, sigma, frames);
    const LimitUsage u = measure_limits(start, frames, speed, timing.limits().max_accel_deg_s2, dt);
    const double need = std::max(u.speed, std::sqrt(u.accel));
    if (need <= 1.0 + 1e-9) return frames;
    c = sigma * need * 1.01;
  }
  return unfitted();
}

}  // namespace

MotionLimits servo_limits(const model::ArmModel& model, double accel_cap_deg_s2) {
  MotionLimits limits;
  for (int i = 0; i < kN; ++i) {
    const model::Joint& j = model.actuated_joint(i);
    const double per_degree = std::abs(j.servo ? j.servo->unit_per_degree : model::deg_to_rad(1.0));
    limits.max_speed_deg_s[i] = j.velocity / per_degree;
    // The config's acceleration is a policy (gentler motion), never more than the servo can
    // (<braccio:servo acceleration> in the URDF).
    const double servo_accel_deg_s2 =
        j.servo ? j.servo->max_acceleration / per_degree : accel_cap_deg_s2;
    limits.max_accel_deg_s2[i] = accel_cap_deg_s2 > 0.0
                                     ? std::min(accel_cap_deg_s2, servo_accel_deg_s2)
                                     : servo_accel_deg_s2;
  }
  return limits;
}

LimitUsage measure_limits(const ServoDegrees& start, const std::vector<ServoDegrees>& frames,
                          const ServoDegrees& speed_deg_s, const ServoDegrees& accel_deg_s2,
                          double servo_frame_s) {
  LimitUsage u;
  ServoDegrees prev = start;
  ServoDegrees v_prev{};
  auto account = [&](const ServoDegrees& v, int frame) {
    for (int i = 0; i < kN; ++i) {
      const double rs = std::abs(v[i]) / speed_deg_s[i];
      const double ra = std::abs(v[i] - v_prev[i]) / servo_frame_s / accel_deg_s2[i];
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
    for (int i = 0; i < kN; ++i) v[i] = (frames[k][i] - prev[i]) / servo_frame_s;
    account(v, static_cast<int>(k));
    prev = frames[k];
  }
  account(ServoDegrees{}, static_cast<int>(frames.size()));  // back to rest
  return u;
}

MotionTiming::MotionTiming(MotionLimits limits, double servo_frame_s, double max_duration_s)
    : limits_(limits), servo_frame_s_(servo_frame_s), max_duration_s_(max_duration_s) {
  if (!(servo_frame_s > 0.0) || !std::isfinite(servo_frame_s))
    throw std::invalid_argument("motion timing: the servo frame period must be positive");
  if (!(max_duration_s > 0.0) || !std::isfinite(max_duration_s))
    throw std::invalid_argument("motion timing: the maximum duration must be positive");
}

Expected<bool, PlanError> MotionTiming::check_frame_count(double frames) const {
  if (frames * servo_frame_s_ <= max_duration_s_ + 1e-9) return true;  // false for NaN
  std::ostringstream s;
  s.precision(3);
  s << "the motion would take " << frames * servo_frame_s_ << " s, more than the limit of "
    << max_duration_s_ << " s (limits.max_job_duration_s): raise the speed, or split the job";
  return unexpected(PlanError{PlanFailure::kLimitExceeded, s.str(), {}});
}

ServoDegrees MotionTiming::speed_at(double fraction) const {
  ServoDegrees v{};
  for (int i = 0; i < kN; ++i) v[i] = limits_.max_speed_deg_s[i] * fraction;
  return v;
}

TimedFrames MotionTiming::straight_move(const ServoDegrees& from, const ServoDegrees& to,
                                        double fraction) const {
  const ServoDegrees v = speed_at(fraction);
  double vn = kInf, an = kInf;
  for (int i = 0; i < kN; ++i) {
    const double d = std::abs(to[i] - from[i]);
    if (d < 1e-9) continue;
    vn = std::min(vn, v[i] / d);
    an = std::min(an, limits_.max_accel_deg_s2[i] / d);
  }
  if (!std::isfinite(vn)) return std::vector<ServoDegrees>{};  // nothing moves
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
  const double dt = servo_frame_s_;
  return stretch_to_fit(*this, from, T, v, [&](int n, double sigma, auto& frames) {
    for (int k = 1; k <= n; ++k)
      frames.push_back(k == n ? to : lerp(from, to, s_of(k * dt / sigma)));
  });
}

TimedFrames MotionTiming::time_path(const std::vector<ServoDegrees>& q, double fraction,
                                    const std::vector<Eigen::Vector3d>* cart,
                                    double max_speed_m_s) const {
  const int N = static_cast<int>(q.size()) - 1;
  if (N < 1) return std::vector<ServoDegrees>{};
  if (N == 1 && !(cart && max_speed_m_s > 0.0)) return straight_move(q[0], q[1], fraction);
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
    if (cart && max_speed_m_s > 0.0) {
      const double len = ((*cart)[k + 1] - (*cart)[k]).norm();
      if (len > 1e-12) rate[k] = std::min(rate[k], max_speed_m_s / len);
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
  const double dt = servo_frame_s_;
  return stretch_to_fit(*this, q[0], T, v, [&](int n, double sigma, auto& frames) {
    int k = 0;
    for (int j = 1; j < n; ++j) {
      const double t = j * dt / sigma;  // in the unstretched clock
      while (k + 1 < N && node_t[k + 1] <= t) ++k;
      const double tau = std::clamp(t - node_t[k], 0.0, seg_t[k]);
      const double acc_s = (sd[k + 1] - sd[k]) / seg_t[k];
      const double u = std::clamp(sd[k] * tau + 0.5 * acc_s * tau * tau, 0.0, 1.0);
      frames.push_back(lerp(q[k], q[k + 1], u));
    }
    frames.push_back(q[N]);
  });
}

}  // namespace braccio::gateway
