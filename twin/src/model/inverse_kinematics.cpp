#include "braccio/model/inverse_kinematics.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>

#include "braccio/model/floor_guard.hpp"
#include "braccio/model/forward_kinematics.hpp"
#include "braccio/model/law_of_cosines.hpp"
#include "braccio/model/servo_calibration.hpp"
#include "braccio/model/units.hpp"
#include "braccio/model/workspace.hpp"

namespace braccio::model {
namespace {

// A solution may exceed a limit by this much (rounding at a boundary of the feasible set);
// it is then clamped onto the limit, which moves the gripper by under 1e-10 m.
constexpr double kLimitSlack = 1e-10;
constexpr double kTwoPi = 2.0 * kPi;

// A joint's range of angles. contains_direction tests an angle given as (cos, sin) without
// atan2, by which side of the range's ends it lies: the hot path of the IK rejects most
// candidate poses this way.
struct Interval {
  double lo = 0.0;
  double hi = 0.0;
  double cos_lo = 1.0, sin_lo = 0.0, cos_hi = 1.0, sin_hi = 0.0;
  bool by_direction = false;  // width <= pi and within (-pi, pi]: the cross test is exact

  bool contains(double v) const { return v >= lo - kLimitSlack && v <= hi + kLimitSlack; }
  bool contains_direction(double c, double s) const {
    if (!by_direction) return contains(std::atan2(s, c));
    return cos_lo * s - sin_lo * c >= -kLimitSlack && c * sin_hi - s * cos_hi >= -kLimitSlack;
  }
  double clamp(double v) const { return std::clamp(v, lo, hi); }
};

Interval from_range(const AngleRange& range) {
  Interval interval;
  interval.lo = range.lo;
  interval.hi = range.hi;
  interval.cos_lo = range.cos_lo;
  interval.sin_lo = range.sin_lo;
  interval.cos_hi = range.cos_hi;
  interval.sin_hi = range.sin_hi;
  interval.by_direction = range.hi - range.lo <= kPi && range.lo > -kPi && range.hi <= kPi;
  return interval;
}

struct Vec2 {  // plain data: arrays of them are not zeroed on every call
  double x;
  double y;
};

// The planar problem's constants, in the lab report's DH angles: theta2 is the upper arm's angle
// from the planar x axis, theta3 the forearm's relative to the upper arm, theta4 the hand's
// relative to the forearm. URDF joints relate to them as
//   q2 = s2 (pi/2 - theta2),  q3 = -s3 theta3,  q4 = -s4 theta4,  q1 = sb theta1.
struct Planar {
  double l2, l3, l4, shoulder_height;
  double sb, s2, s3, s4;
  Interval base, theta2, theta3, theta4;

  explicit Planar(const ArmModel& model) {
    const PlanarChain& chain = model.planar_chain();
    l2 = chain.upper_arm;
    l3 = chain.forearm;
    l4 = chain.hand;
    shoulder_height = chain.shoulder_height;
    sb = chain.base_axis_sign;
    s2 = chain.pitch_axis_sign[0];
    s3 = chain.pitch_axis_sign[1];
    s4 = chain.pitch_axis_sign[2];
    base = from_range(chain.dh_range[0]);
    theta2 = from_range(chain.dh_range[1]);
    theta3 = from_range(chain.dh_range[2]);
    theta4 = from_range(chain.dh_range[3]);
    // |wrist|^2 = l2^2 + l3^2 + 2 l2 l3 cos(theta3); the lab report branch has theta3 in [0, pi],
    // so its shortest wrist distance is at min(hi3, pi); the mirror's at max(lo3, -pi).
    const double lab_report_cos = theta3.hi >= 0 ? theta3.cos_hi : 1.0;
    const double mirror_cos = theta3.lo <= 0 ? theta3.cos_lo : 1.0;
    min_wrist_sq[0] = l2 * l2 + l3 * l3 + 2 * l2 * l3 * lab_report_cos;
    min_wrist_sq[1] = l2 * l2 + l3 * l3 + 2 * l2 * l3 * mirror_cos;
    max_wrist_sq = (l2 + l3) * (l2 + l3);
  }
  double min_wrist_sq[2];  // the lab report's branch, mirror
  double max_wrist_sq;
  double reach() const { return l2 + l3 + l4; }
};

struct PlanarPose {
  double theta2, theta3, theta4;
  double phi_unwrapped;
  ElbowBranch branch;
};

// The planar pose for target t with the hand pointing along the unit vector u (the approach
// angle phi as (cos phi, sin phi)), or empty if the wrist point is out of reach or a joint
// leaves its limits.
std::optional<PlanarPose> solve_planar(const Planar& P, Vec2 t, Vec2 u, ElbowBranch branch) {
  const double wx = t.x - P.l4 * u.x;
  const double wy = t.y - P.l4 * u.y;
  const double d2 = wx * wx + wy * wy;
  // Cheap rejection before any root: beyond the stretched arm, or nearer than the elbow's
  // limit allows (generous slack: the exact test follows).
  const int b = branch == ElbowBranch::kLabReport ? 0 : 1;
  if (d2 > P.max_wrist_sq * (1 + 1e-9) || d2 < P.min_wrist_sq[b] * (1 - 1e-9)) return std::nullopt;
  const double d = std::sqrt(d2);
  if (!(d > 1e-12)) return std::nullopt;
  // One triangle (shoulder, elbow, wrist) with sides l2, l3, d: the law of cosines gives the
  // angle at the shoulder (beta, between d and l2) and at the elbow (gamma, between l2, l3).
  const std::optional<double> area = triangle_area(d, P.l2, P.l3);
  if (!area) return std::nullopt;
  const double sin_beta = 2.0 * *area / (d * P.l2);
  const double cos_beta = (d * d + P.l2 * P.l2 - P.l3 * P.l3) / (2.0 * d * P.l2);
  const double sin_gamma = 2.0 * *area / (P.l2 * P.l3);
  const double cos_gamma = (P.l2 * P.l2 + P.l3 * P.l3 - d * d) / (2.0 * P.l2 * P.l3);

  const double sign = branch == ElbowBranch::kLabReport ? 1.0 : -1.0;
  // Upper arm: the wrist direction turned by -sign * beta. Forearm: that turned by
  // theta3 = sign * (pi - gamma). Hand relative to the forearm: what is left to u.
  const double ux = wx / d, uy = wy / d;
  const double c2 = ux * cos_beta + sign * uy * sin_beta;
  const double s2 = uy * cos_beta - sign * ux * sin_beta;
  const double c3 = -cos_gamma, s3 = sign * sin_gamma;
  const double fx = c2 * c3 - s2 * s3, fy = s2 * c3 + c2 * s3;
  const double c4 = fx * u.x + fy * u.y, s4 = fx * u.y - fy * u.x;
  if (!P.theta2.contains_direction(c2, s2) || !P.theta3.contains_direction(c3, s3) ||
      !P.theta4.contains_direction(c4, s4)) {
    return std::nullopt;
  }
  PlanarPose pose{};
  pose.branch = branch;
  pose.theta2 = std::atan2(s2, c2);
  pose.theta3 = std::atan2(s3, c3);
  pose.theta4 = std::atan2(s4, c4);
  pose.theta2 = P.theta2.clamp(pose.theta2);
  pose.theta3 = P.theta3.clamp(pose.theta3);
  pose.theta4 = P.theta4.clamp(pose.theta4);
  pose.phi_unwrapped = pose.theta2 + pose.theta3 + pose.theta4;
  return pose;
}

std::optional<PlanarPose> solve_planar(const Planar& P, Vec2 t, double phi, ElbowBranch branch) {
  return solve_planar(P, t, Vec2{std::cos(phi), std::sin(phi)}, branch);
}

// Circle (c1, r1) with circle (c2, r2): 0, 1 (tangent to rounding) or 2 points.
int intersect_circles(Vec2 c1, double r1, Vec2 c2, double r2, Vec2 out[2]) {
  const double dx = c2.x - c1.x, dy = c2.y - c1.y;
  const double d = std::sqrt(dx * dx + dy * dy);
  const double tolerance = 1e-12 * (r1 + r2 + d);
  if (!(d > 1e-15) || d > r1 + r2 + tolerance || d < std::abs(r1 - r2) - tolerance) return 0;
  const double a = (d * d + r1 * r1 - r2 * r2) / (2.0 * d);
  const double h2 = r1 * r1 - a * a;
  const double h = h2 > 0 ? std::sqrt(h2) : 0.0;
  const double ux = dx / d, uy = dy / d;
  out[0] = {c1.x + a * ux - h * uy, c1.y + a * uy + h * ux};
  if (h == 0.0) return 1;
  out[1] = {c1.x + a * ux + h * uy, c1.y + a * uy - h * ux};
  return 2;
}

constexpr int kMaxCandidates = 16;
constexpr unsigned kLabReportBranch = 1, kMirrorBranch = 2, kBothBranches = 3;

struct Boundary {
  Vec2 u;             // hand direction
  unsigned branches;  // the branches whose feasible set this can bound
};

// The branch whose elbow, for wrist w, is at e: the lab report's elbow lies clockwise of the
// shoulder-to-wrist line.
unsigned branch_of_elbow(Vec2 w, Vec2 e) {
  // |cross| = |w| |e| sin(beta), |w| and |e| a few tenths of a metre: under 1e-14 m^2 the
  // arm is stretched to rounding and both branches coincide.
  const double cross = w.x * e.y - w.y * e.x;
  if (std::abs(cross) <= 1e-14) return kBothBranches;
  return cross < 0 ? kLabReportBranch : kMirrorBranch;
}

// Every hand direction (unit vector) at which a constraint of a branch is exactly active.
// The feasible set of each branch is a union of closed arcs of approach angles whose ends are
// among these, so the feasible phi nearest any angle is that angle or one of these.
int boundary_candidates(const Planar& P, Vec2 t, Boundary out[kMaxCandidates]) {
  int count = 0;
  Vec2 points[2];
  const double inverse_l4 = 1.0 / P.l4;
  const auto hand_angle = [&](Vec2 w) {  // |t - w| = l4 by construction
    return Vec2{(t.x - w.x) * inverse_l4, (t.y - w.y) * inverse_l4};
  };
  const Vec2 origin{0.0, 0.0};

  // |wrist| at full stretch, and at the elbow's limits (|w|^2 = l2^2 + l3^2 + 2 l2 l3 cos th3).
  const double elbow_cos[2] = {P.theta3.cos_lo, P.theta3.cos_hi};
  double radii[3] = {P.l2 + P.l3, 0.0, 0.0};
  for (int k = 0; k < 2; ++k) {
    radii[k + 1] =
        std::sqrt(std::max(0.0, P.l2 * P.l2 + P.l3 * P.l3 + 2.0 * P.l2 * P.l3 * elbow_cos[k]));
  }
  for (int k = 0; k < 3; ++k) {
    if (k == 2 && radii[2] == radii[1]) break;  // symmetric elbow limits: one circle
    const int n = intersect_circles(origin, radii[k], t, P.l4, points);
    for (int i = 0; i < n; ++i) out[count++] = {hand_angle(points[i]), kBothBranches};
  }
  // Upper arm at a shoulder limit: the elbow is fixed, the wrist is l3 from it and l4 from t.
  for (const Vec2 end :
       {Vec2{P.theta2.cos_lo, P.theta2.sin_lo}, Vec2{P.theta2.cos_hi, P.theta2.sin_hi}}) {
    const Vec2 elbow{P.l2 * end.x, P.l2 * end.y};
    const int n = intersect_circles(elbow, P.l3, t, P.l4, points);
    for (int i = 0; i < n; ++i) {
      out[count++] = {hand_angle(points[i]), branch_of_elbow(points[i], elbow)};
    }
  }
  // Hand at a wrist limit v relative to the forearm: |t - elbow| is fixed by v.
  for (const Vec2 end : {Vec2{P.theta4.lo, P.theta4.cos_lo}, Vec2{P.theta4.hi, P.theta4.cos_hi}}) {
    const double limit = end.x, cos_limit = end.y;
    const double reach =
        std::sqrt(std::max(0.0, P.l3 * P.l3 + P.l4 * P.l4 + 2.0 * P.l3 * P.l4 * cos_limit));
    Vec2 elbows[2];
    const int ne = intersect_circles(origin, P.l2, t, reach, elbows);
    for (int e = 0; e < ne; ++e) {
      const int nw = intersect_circles(elbows[e], P.l3, t, P.l4, points);
      for (int i = 0; i < nw; ++i) {
        const Vec2 fore{points[i].x - elbows[e].x, points[i].y - elbows[e].y};
        const Vec2 hand{t.x - points[i].x, t.y - points[i].y};
        // |turn| = |limit| by construction; keep the wrist point that turns the right way.
        const double cross = fore.x * hand.y - fore.y * hand.x;
        if ((cross >= 0) == (limit >= 0) && count < kMaxCandidates) {
          out[count++] = {hand_angle(points[i]), branch_of_elbow(points[i], elbows[e])};
        }
      }
    }
  }
  return count;
}

std::string format_mm_point(const Eigen::Vector3d& p) {
  char text[96];
  std::snprintf(text, sizeof text, "(%.6g, %.6g, %.6g) mm", m_to_mm(p.x()), m_to_mm(p.y()),
                m_to_mm(p.z()));
  return text;
}

// The target in the arm's plane, for one base angle.
struct PlanarTarget {
  double theta1;  // base angle about +z (rad)
  bool flipped;
  Vec2 t;  // planar target: (signed reach, height above the shoulder axis)
};

struct Solver {
  const ArmModel& model;
  const IkRequest& request;
  Planar P;
  JointPositions reference;

  Solver(const ArmModel& m, const IkRequest& r)
      : model(m), request(r), P(m), reference(r.current.value_or(m.home())) {}

  JointPositions to_joints(const PlanarTarget& target, const PlanarPose& pose) const {
    JointPositions q;
    q[kBase] = P.sb * target.theta1;
    q[kShoulder] = P.s2 * (kPi / 2 - pose.theta2);
    q[kElbow] = -P.s3 * pose.theta3;
    q[kWristPitch] = -P.s4 * pose.theta4;
    q[kWristRoll] = request.wrist_roll;
    q[kGripper] = request.gripper;
    return q;
  }

  IkSolution to_solution(const PlanarTarget& target, const PlanarPose& pose) const {
    IkSolution solution;
    solution.q = to_joints(target, pose);
    solution.approach_angle = pose.phi_unwrapped;
    solution.branch = pose.branch;
    solution.base_flipped = target.flipped;
    return solution;
  }

  // The base angles that put the target in the arm's plane within the base's range: the
  // direct one, else the lab report's flip (and both only when the target is on the range's edge).
  int planar_targets(PlanarTarget out[2]) const {
    const Eigen::Vector3d& p = request.p_WG;
    const double radial = std::sqrt(p.x() * p.x() + p.y() * p.y());  // hypot is 4x dearer
    const double height = p.z() - P.shoulder_height;
    double direct = std::atan2(p.y(), p.x());
    if (radial < 1e-12) direct = P.base.clamp(P.sb * reference[kBase]);  // on the axis: stay
    int count = 0;
    if (P.base.contains(direct)) out[count++] = {P.base.clamp(direct), false, {radial, height}};
    const double flipped = direct < 0 ? direct + kPi : direct - kPi;
    if (P.base.contains(flipped) &&
        (count == 0 || request.strategy != IkStrategy::kLabReportSweep)) {
      out[count++] = {P.base.clamp(flipped), true, {-radial, height}};
    }
    return count;
  }

  double distance_to_reference(const JointPositions& q) const {
    return (q.head<kArmJointCount>() - reference.head<kArmJointCount>()).squaredNorm();
  }

  std::optional<FloorViolation> floor_violation(const JointPositions& q) const {
    if (!request.check_floor) return std::nullopt;
    return check_floor(model, q);
  }

  IkFailure no_solution(const PlanarTarget* targets, int target_count,
                        const std::optional<FloorViolation>& floor) const {
    const std::string where = "target " + format_mm_point(request.p_WG);
    if (floor) {
      return {IkFailureReason::kBelowFloor,
              where + " is reachable only by poses under the floor guard: " + floor->message};
    }
    if (target_count == 0) {
      return {IkFailureReason::kJointLimit, where + " needs a base angle outside the base's range"};
    }
    const Vec2 t = targets[0].t;
    const double distance = std::hypot(t.x, t.y);
    char text[256];
    if (distance > P.reach() * (1 + 1e-12)) {
      std::snprintf(text, sizeof text,
                    " is beyond reach: %.6g mm from the shoulder axis, the stretched arm reaches "
                    "%.6g mm",
                    m_to_mm(distance), m_to_mm(P.reach()));
      return {IkFailureReason::kBeyondReach, where + text};
    }
    const auto range = [&](int joint) {
      const ServoRange r = servo_range(model, joint);
      char part[64];
      std::snprintf(part, sizeof part, "%s %g..%g deg", model.actuated_joint(joint).name.c_str(),
                    r.low_deg, r.high_deg);
      return std::string(part);
    };
    std::string approach = "no approach angle";
    if (request.strategy == IkStrategy::kGivenApproach) {
      char angle[64];
      std::snprintf(angle, sizeof angle, "at the approach angle %.2f deg no pose",
                    rad_to_deg(request.approach_angle));
      approach = angle;
    }
    return {IkFailureReason::kJointLimit, where + " is within reach, but " + approach +
                                              " keeps every joint within its servo range (" +
                                              range(kShoulder) + ", " + range(kElbow) + ", " +
                                              range(kWristPitch) + ")"};
  }

  IkResult top_down(const PlanarTarget* targets, int target_count) const {
    // Candidates: straight down first, then (if that does not solve) every boundary of the
    // feasible set, nearest to straight down first. The angle from straight down grows as
    // the hand direction's vertical component u.y grows, so u.y orders them without atan2.
    struct Candidate {
      Vec2 u;
      int target;
      unsigned branches;
      double from_down() const { return std::atan2(std::abs(u.x), -u.y); }
    };
    // Candidates whose u.y differ by more than this are never tied (|d u.y| <= |d angle|).
    constexpr double kTieUy = 1e-9;
    constexpr double kTie = 1e-9;  // rad: approach angles closer than this are equally good
    std::array<Candidate, 2 * (kMaxCandidates + 1)> candidates;
    int candidate_count = 0;
    for (int k = 0; k < target_count; ++k)
      candidates[static_cast<size_t>(candidate_count++)] = {{0.0, -1.0}, k, kBothBranches};

    struct Option {  // plain data: no zeroing of the whole array on every call
      double joint_distance;
      PlanarPose pose;
      int target;
    };
    std::array<Option, 4 * (kMaxCandidates + 1)> options;
    std::optional<FloorViolation> first_floor;
    bool boundaries_added = false;
    for (int next = 0; next < candidate_count;) {
      // One group: every candidate as close to straight down as candidates[next].
      const Candidate& leader = candidates[static_cast<size_t>(next)];
      int option_count = 0;
      for (int member = next; next < candidate_count; ++next) {
        const Candidate& c = candidates[static_cast<size_t>(next)];
        if (next > member &&
            (c.u.y > leader.u.y + kTieUy || c.from_down() > leader.from_down() + kTie)) {
          break;
        }
        for (ElbowBranch branch : {ElbowBranch::kLabReport, ElbowBranch::kMirror}) {
          if (!(c.branches &
                (branch == ElbowBranch::kLabReport ? kLabReportBranch : kMirrorBranch)))
            continue;
          const std::optional<PlanarPose> pose = solve_planar(P, targets[c.target].t, c.u, branch);
          if (!pose) continue;
          Option& option = options[static_cast<size_t>(option_count++)];
          option.pose = *pose;
          option.target = c.target;
          option.joint_distance = distance_to_reference(to_joints(targets[c.target], *pose));
        }
      }
      if (option_count > 1) {
        std::sort(
            options.begin(), options.begin() + option_count,
            [](const Option& a, const Option& b) { return a.joint_distance < b.joint_distance; });
      }
      for (int i = 0; i < option_count; ++i) {
        const Option& option = options[static_cast<size_t>(i)];
        IkSolution solution = to_solution(targets[option.target], option.pose);
        const auto floor = floor_violation(solution.q);
        if (!floor) return solution;
        if (!first_floor) first_floor = floor;
      }
      if (next == candidate_count && !boundaries_added) {
        boundaries_added = true;
        for (int k = 0; k < target_count; ++k) {
          Boundary boundaries[kMaxCandidates];
          const int n = boundary_candidates(P, targets[k].t, boundaries);
          for (int i = 0; i < n; ++i) {
            candidates[static_cast<size_t>(candidate_count++)] = {boundaries[i].u, k,
                                                                  boundaries[i].branches};
          }
        }
        // Insertion sort: a dozen entries, and cheaper than std::sort's dispatch.
        for (int i = next + 1; i < candidate_count; ++i) {
          const Candidate moving = candidates[static_cast<size_t>(i)];
          int j = i;
          for (; j > next && candidates[static_cast<size_t>(j - 1)].u.y > moving.u.y; --j) {
            candidates[static_cast<size_t>(j)] = candidates[static_cast<size_t>(j - 1)];
          }
          candidates[static_cast<size_t>(j)] = moving;
        }
      }
    }
    if (first_floor) {
      if (std::optional<IkSolution> clear = nearest_clear_of_floor(targets, target_count)) {
        return *clear;
      }
    }
    return unexpected(no_solution(targets, target_count, first_floor));
  }

  // Every candidate is under the floor guard, yet a pose inside a feasible arc may clear it:
  // the guard's own edges are not among the candidates. So walk out from straight down both
  // ways on a fine grid of approach angles; at the first angle with a clear pose, the one
  // nearest the current pose. Only refusals pay for this.
  std::optional<IkSolution> nearest_clear_of_floor(const PlanarTarget* targets,
                                                   int target_count) const {
    constexpr double kStep = kPi / 720;  // 0.25 degrees
    for (int k = 1; k <= 720; ++k) {
      std::optional<IkSolution> best;
      double best_distance = 0.0;
      for (const double phi : {-kPi / 2 - k * kStep, -kPi / 2 + k * kStep}) {
        const Vec2 u{std::cos(phi), std::sin(phi)};
        for (int t = 0; t < target_count; ++t) {
          for (ElbowBranch branch : {ElbowBranch::kLabReport, ElbowBranch::kMirror}) {
            const std::optional<PlanarPose> pose = solve_planar(P, targets[t].t, u, branch);
            if (!pose) continue;
            IkSolution solution = to_solution(targets[t], *pose);
            if (floor_violation(solution.q)) continue;
            const double distance = distance_to_reference(solution.q);
            if (!best || distance < best_distance) {
              best = solution;
              best_distance = distance;
            }
          }
        }
      }
      if (best) return best;
    }
    return std::nullopt;
  }

  IkResult given_approach(const PlanarTarget* targets, int target_count) const {
    const Vec2 u{std::cos(request.approach_angle), std::sin(request.approach_angle)};
    std::optional<IkSolution> best;
    double best_distance = 0.0;
    std::optional<FloorViolation> first_floor;
    for (int k = 0; k < target_count; ++k) {
      for (ElbowBranch branch : {ElbowBranch::kLabReport, ElbowBranch::kMirror}) {
        const std::optional<PlanarPose> pose = solve_planar(P, targets[k].t, u, branch);
        if (!pose) continue;
        IkSolution solution = to_solution(targets[k], *pose);
        if (auto floor = floor_violation(solution.q)) {
          if (!first_floor) first_floor = floor;
          continue;
        }
        const double distance = distance_to_reference(solution.q);
        if (!best || distance < best_distance) {
          best = solution;
          best_distance = distance;
        }
      }
    }
    if (best) return *best;
    return unexpected(no_solution(targets, target_count, first_floor));
  }

  IkResult lab_report_sweep(const PlanarTarget* targets, int target_count) const {
    // The lab report tries phi = -360, -359, ..., 360 degrees and keeps the first solution. The
    // feasible set of each branch is a union of arcs bounded by the boundary candidates, and
    // along one arc the lab report's unwrapped phi (theta2 + theta3 + theta4) is the wrapped one
    // plus a fixed number of turns; so only the first whole degree of each arc needs solving.
    if (target_count == 0) return unexpected(no_solution(targets, 0, std::nullopt));
    const PlanarTarget& target = targets[0];  // the lab report's base angle: direct, else flipped
    Boundary boundaries[kMaxCandidates];
    const int n_boundaries = boundary_candidates(P, target.t, boundaries);
    double phis[kMaxCandidates + 1];
    int n = 0;
    for (int i = 0; i < n_boundaries; ++i)
      phis[n++] = std::atan2(boundaries[i].u.y, boundaries[i].u.x);
    if (n == 0) phis[n++] = -kPi;  // no boundary: each branch is feasible everywhere or nowhere
    std::sort(phis, phis + n);

    std::optional<IkSolution> best;
    int best_degree = 361;
    for (int i = 0; i < n; ++i) {
      const double start = phis[i];
      const double end = i + 1 < n ? phis[i + 1] : phis[0] + kTwoPi;
      if (!(end - start > 1e-12)) continue;
      const double middle = 0.5 * (start + end);
      for (ElbowBranch branch : {ElbowBranch::kLabReport, ElbowBranch::kMirror}) {
        const std::optional<PlanarPose> mid = solve_planar(P, target.t, middle, branch);
        if (!mid) continue;
        const double turns = std::round((mid->phi_unwrapped - middle) / kTwoPi) * kTwoPi;
        const int first =
            std::max(-360, static_cast<int>(std::ceil(rad_to_deg(start + turns) - 1e-6)));
        const int last =
            std::min(360, static_cast<int>(std::floor(rad_to_deg(end + turns) + 1e-6)));
        for (int degree = first; degree <= last && degree <= best_degree; ++degree) {
          const double phi = deg_to_rad(degree);
          const std::optional<PlanarPose> pose = solve_planar(P, target.t, phi, branch);
          if (!pose || std::abs(pose->phi_unwrapped - phi) > 1e-6) continue;  // rounding at an end
          // At equal degrees the lab report's branch (tried first) wins.
          if (degree < best_degree ||
              (degree == best_degree && branch == ElbowBranch::kLabReport)) {
            best_degree = degree;
            best = to_solution(target, *pose);
          }
          break;
        }
      }
    }
    if (!best) return unexpected(no_solution(targets, target_count, std::nullopt));
    std::optional<FloorViolation> first_floor = floor_violation(best->q);
    if (!first_floor) return *best;

    // The first solution is under the floor guard: go on sweeping, degree by degree as the
    // lab report does, for the first one that clears it. Rare, and bounded by 1442 planar solves.
    for (int degree = best_degree; degree <= 360; ++degree) {
      for (ElbowBranch branch : {ElbowBranch::kLabReport, ElbowBranch::kMirror}) {
        const double phi = deg_to_rad(degree);
        const std::optional<PlanarPose> pose = solve_planar(P, target.t, phi, branch);
        if (!pose || std::abs(pose->phi_unwrapped - phi) > 1e-6) continue;
        IkSolution solution = to_solution(target, *pose);
        if (!floor_violation(solution.q)) return solution;
      }
    }
    return unexpected(no_solution(targets, target_count, first_floor));
  }
};

std::optional<IkFailure> check_request(const ArmModel& model, const IkRequest& request) {
  const auto non_finite = [](const std::string& what) {
    return IkFailure{IkFailureReason::kNonFiniteInput,
                     what +
                         " is not a finite number; coordinates are finite millimetres and "
                         "angles finite degrees"};
  };
  static constexpr const char* kAxis[3] = {"x", "y", "z"};
  for (int i = 0; i < 3; ++i) {
    if (!std::isfinite(request.p_WG[i])) return non_finite(std::string("target ") + kAxis[i]);
  }
  if (!std::isfinite(request.wrist_roll)) return non_finite("wrist roll");
  if (!std::isfinite(request.approach_angle)) return non_finite("approach angle");
  if (!std::isfinite(request.gripper)) return non_finite("gripper");
  if (request.current && !request.current->allFinite()) return non_finite("the current pose");

  JointPositions probe = model.home();
  probe[kWristRoll] = request.wrist_roll;
  probe[kGripper] = request.gripper;
  if (auto why = check_joint_limits(model, probe)) {
    return IkFailure{IkFailureReason::kJointLimit, *why};
  }
  if (request.check_workspace) {
    if (auto why = workspace_violation(model.workspace(), request.p_WG)) {
      return IkFailure{IkFailureReason::kOutsideWorkspace, *why};
    }
  }
  return std::nullopt;
}

}  // namespace

Expected<std::vector<IkSolution>, IkFailure> solve_ik_common_approach(
    const ArmModel& model, const std::vector<IkRequest>& requests) {
  // Each target alone first: its own refusal is the one a person can act on.
  for (const IkRequest& request : requests) {
    IkRequest alone = request;
    alone.strategy = IkStrategy::kTopDown;
    if (IkResult result = solve_ik(model, alone); !result) return unexpected(result.error());
  }
  // Every target's feasible approach angles are unions of arcs bounded by its boundary
  // candidates; so is their intersection, so the common angle nearest straight down is
  // straight down itself or one of the candidates of some target.
  std::vector<Vec2> candidates{{0.0, -1.0}};
  for (const IkRequest& request : requests) {
    const Solver solver(model, request);
    PlanarTarget targets[2];
    const int count = solver.planar_targets(targets);
    for (int k = 0; k < count; ++k) {
      Boundary boundaries[kMaxCandidates];
      const int n = boundary_candidates(solver.P, targets[k].t, boundaries);
      for (int i = 0; i < n; ++i) candidates.push_back(boundaries[i].u);
    }
  }
  std::stable_sort(candidates.begin(), candidates.end(),
                   [](const Vec2& a, const Vec2& b) { return a.y < b.y; });
  bool floor_refused = false;
  const auto solve_all_at = [&](double phi) -> std::optional<std::vector<IkSolution>> {
    std::vector<IkSolution> solutions;
    for (const IkRequest& request : requests) {
      IkRequest at = request;
      at.strategy = IkStrategy::kGivenApproach;
      at.approach_angle = phi;
      at.check_workspace = false;  // checked alone above
      IkResult result = solve_ik(model, at);
      if (!result) {
        floor_refused = floor_refused || result.error().reason == IkFailureReason::kBelowFloor;
        return std::nullopt;
      }
      solutions.push_back(*result);
    }
    return solutions;
  };
  // The floor guard's edges are not among the candidates: where it refused one, an angle inside
  // an arc may still clear it. So then walk out from straight down on the grid top_down uses,
  // as far as the first candidate that serves all (or all the way round).
  constexpr double kStep = kPi / 720;  // 0.25 degrees
  const auto walk_from_down = [&](double up_to) -> std::optional<std::vector<IkSolution>> {
    for (int k = 1; k <= 720 && k * kStep < up_to; ++k) {
      for (const double phi : {-kPi / 2 - k * kStep, -kPi / 2 + k * kStep}) {
        if (auto solutions = solve_all_at(phi)) return solutions;
      }
    }
    return std::nullopt;
  };
  for (const Vec2& u : candidates) {
    const double phi = std::atan2(u.y, u.x);
    if (auto solutions = solve_all_at(phi)) {
      if (floor_refused) {
        const double from_down = std::abs(std::remainder(phi + kPi / 2, kTwoPi));
        if (auto nearer = walk_from_down(from_down)) return *nearer;
      }
      return *solutions;
    }
  }
  if (floor_refused) {
    if (auto solutions = walk_from_down(kPi + kStep)) return *solutions;
  }
  std::string where;
  for (const IkRequest& request : requests) {
    where += (where.empty() ? "" : ", ") + format_mm_point(request.p_WG);
  }
  return unexpected(IkFailure{IkFailureReason::kJointLimit,
                              "each of " + where +
                                  " is reachable, but not with one approach angle for all: a held "
                                  "object cannot keep its attitude between them"});
}

const char* to_string(IkFailureReason reason) {
  switch (reason) {
    case IkFailureReason::kNonFiniteInput:
      return "non-finite input";
    case IkFailureReason::kOutsideWorkspace:
      return "outside the workspace";
    case IkFailureReason::kBeyondReach:
      return "beyond reach";
    case IkFailureReason::kJointLimit:
      return "joint limit";
    case IkFailureReason::kBelowFloor:
      return "below the floor";
  }
  return "unknown";
}

IkResult solve_ik(const ArmModel& model, const IkRequest& request) {
  if (auto failure = check_request(model, request)) return unexpected(std::move(*failure));
  const Solver solver(model, request);
  PlanarTarget targets[2];
  const int count = solver.planar_targets(targets);
  switch (request.strategy) {
    case IkStrategy::kLabReportSweep:
      return solver.lab_report_sweep(targets, count);
    case IkStrategy::kGivenApproach:
      return solver.given_approach(targets, count);
    case IkStrategy::kTopDown:
      break;
  }
  return solver.top_down(targets, count);
}

std::optional<IkSolution> solve_at_approach_angle(const ArmModel& model,
                                                  const Eigen::Vector3d& p_WG, double phi,
                                                  ElbowBranch branch, double wrist_roll,
                                                  double gripper) {
  IkRequest request;
  request.p_WG = p_WG;
  request.wrist_roll = wrist_roll;
  request.gripper = gripper;
  request.strategy = IkStrategy::kLabReportSweep;  // the lab report's base angle choice
  if (!p_WG.allFinite() || !std::isfinite(phi)) return std::nullopt;
  const Solver solver(model, request);
  PlanarTarget targets[2];
  if (solver.planar_targets(targets) == 0) return std::nullopt;
  const std::optional<PlanarPose> pose = solve_planar(solver.P, targets[0].t, phi, branch);
  if (!pose) return std::nullopt;
  return solver.to_solution(targets[0], *pose);
}

}  // namespace braccio::model
