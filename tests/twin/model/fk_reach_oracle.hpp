#pragma once
// A judge of "no pose reaches this target" that shares nothing with the IK it judges: it knows
// the arm only through forward kinematics and the URDF's joint limits, never the planar
// chain, the law of cosines, the workspace or the floor guard's code.
//
// It searches joint space (base, shoulder, elbow, wrist pitch; wrist roll and gripper are the
// request's) for a pose within the limits whose gripper centre is at the target, and, when
// asked, whose hand points along the approach angle phi: cos(phi) times the base's forward
// direction plus sin(phi) times up (the IK's convention, so phi = -90 deg is straight down).
// The search: every node of a grid over the joint box, the best few of each (base side, elbow
// side) quadrant refined by Levenberg-Marquardt on the forward kinematics, projected onto the
// limits. "None found" is a claim about that grid, which is why its density is a parameter.

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <optional>
#include <stdexcept>
#include <vector>

#include "braccio/model/arm_model.hpp"
#include "braccio/model/forward_kinematics.hpp"
#include "braccio/model/units.hpp"

namespace braccio::model::testing {

struct ReachQuery {
  Eigen::Vector3d p_WG = Eigen::Vector3d::Zero();  // gripper centre target, metres, world
  std::optional<double> approach_angle;            // phi (rad), or any hand direction
  double wrist_roll = 0.0;
  double gripper = 0.0;
};

struct Reach {
  std::optional<JointPositions> q;  // a pose within the limits that meets the query
  double best_error = std::numeric_limits<double>::infinity();  // metres, the closest found
};

class FkReachOracle {
 public:
  static constexpr int kSearched = 4;  // base, shoulder, elbow, wrist pitch
  using Vector = Eigen::Matrix<double, kSearched, 1>;
  /// A pose "reaches" when its residual (position, and the hand direction scaled by this
  /// length) is under kTolerance.
  static constexpr double kTolerance = 1e-9;         // metres
  static constexpr double kDirectionWeight = 0.185;  // metres per unit of direction error

  explicit FkReachOracle(const ArmModel& model, int grid_per_joint = 7, int seeds_per_quadrant = 3)
      : model_(model),
        grid_per_joint_(grid_per_joint),
        seeds_per_quadrant_(seeds_per_quadrant),
        base_child_(model.actuated_joint(kBase).child_link) {
    for (int i = 0; i < kSearched; ++i) {
      lower_[i] = model.actuated_joint(i).lower;
      upper_[i] = model.actuated_joint(i).upper;
    }
  }

  /// Some pose within the limits meeting the query, or the smallest residual found.
  Reach find(const ReachQuery& query) const {
    Reach reach;
    for_each_solution(query, [&](const JointPositions& q, double error) {
      reach.best_error = std::min(reach.best_error, error);
      if (error < kTolerance) {
        reach.q = q;
        return true;
      }
      return false;
    });
    return reach;
  }

  /// Every distinct pose the search converges to (its refinements from every seed), each
  /// passed to accept(q, error) until accept returns true.
  template <typename Accept>
  void for_each_solution(const ReachQuery& query, Accept accept) const {
    if (!query.p_WG.allFinite()) return;
    // The grid's nodes sorted by residual within each (base sign, elbow sign) quadrant: the
    // elbow's sign tells the two elbow branches apart and the base's the two sides, so every
    // pose family gets seeds of its own.
    std::array<std::vector<std::pair<double, Vector>>, 4> quadrants;
    const int n = grid_per_joint_;
    std::array<int, kSearched> index{};
    Vector x;
    for (bool done = false; !done;) {
      for (int i = 0; i < kSearched; ++i) {
        x[i] = lower_[i] + (upper_[i] - lower_[i]) * (index[i] + 0.5) / n;
      }
      const int quadrant = (x[kBase] >= 0 ? 2 : 0) + (x[kElbow] >= 0 ? 1 : 0);
      quadrants[static_cast<size_t>(quadrant)].emplace_back(residual(query, x).squaredNorm(), x);
      done = true;
      for (int i = 0; i < kSearched && done; ++i) {
        if (++index[static_cast<size_t>(i)] < n) {
          done = false;
        } else {
          index[static_cast<size_t>(i)] = 0;
        }
      }
    }
    std::vector<Vector> found;
    for (auto& seeds : quadrants) {
      const size_t keep = std::min(seeds.size(), static_cast<size_t>(seeds_per_quadrant_));
      std::partial_sort(seeds.begin(), seeds.begin() + static_cast<long>(keep), seeds.end(),
                        [](const auto& a, const auto& b) { return a.first < b.first; });
      for (size_t s = 0; s < keep; ++s) {
        const Vector refined = refine(query, seeds[s].second);
        const bool seen = std::any_of(found.begin(), found.end(), [&](const Vector& other) {
          return (other - refined).norm() < 1e-6;
        });
        if (seen) continue;
        found.push_back(refined);
        if (accept(pose(query, refined), residual(query, refined).norm())) return;
      }
    }
  }

  /// The hand's approach angle phi of pose q, in (-pi, pi], read from the forward kinematics.
  double approach_angle_of(const JointPositions& q) const {
    const std::vector<Eigen::Isometry3d> X_WL = forward_kinematics(model_, q);
    const Eigen::Vector3d hand =
        X_WL[static_cast<size_t>(model_.gripper_centre_link())].linear().col(2);
    return std::atan2(hand.z(), hand.dot(forward(X_WL)));
  }

 private:
  // The base's forward direction: its child frame's x, the direction a positive shoulder
  // angle tips the arm (the URDF's convention at base 0, turned with the base).
  Eigen::Vector3d forward(const std::vector<Eigen::Isometry3d>& X_WL) const {
    return X_WL[static_cast<size_t>(base_child_)].linear().col(0);
  }

  JointPositions pose(const ReachQuery& query, const Vector& x) const {
    JointPositions q;
    q << x, query.wrist_roll, query.gripper;
    return q;
  }

  Eigen::Matrix<double, 6, 1> residual(const ReachQuery& query, const Vector& x) const {
    forward_kinematics(model_, pose(query, x), X_WL_);
    const Eigen::Isometry3d& X_WG = X_WL_[static_cast<size_t>(model_.gripper_centre_link())];
    Eigen::Matrix<double, 6, 1> r = Eigen::Matrix<double, 6, 1>::Zero();
    r.head<3>() = X_WG.translation() - query.p_WG;
    if (query.approach_angle) {
      const Eigen::Vector3d wanted = std::cos(*query.approach_angle) * forward(X_WL_) +
                                     std::sin(*query.approach_angle) * Eigen::Vector3d::UnitZ();
      r.tail<3>() = kDirectionWeight * (X_WG.linear().col(2) - wanted);
    }
    return r;
  }

  // Levenberg-Marquardt from x, every step projected onto the joint box; a joint on a limit
  // that the gradient pushes outwards is held there for that step.
  Vector refine(const ReachQuery& query, Vector x) const {
    constexpr double kStep = 1e-7;  // rad, forward differences
    double damping = 1e-3;
    Eigen::Matrix<double, 6, 1> r = residual(query, x);
    double cost = r.squaredNorm();
    for (int iteration = 0; iteration < 100 && cost > kTolerance * kTolerance * 1e-4; ++iteration) {
      Eigen::Matrix<double, 6, kSearched> J;
      for (int i = 0; i < kSearched; ++i) {
        Vector moved = x;
        moved[i] += x[i] + kStep > upper_[i] ? -kStep : kStep;
        J.col(i) = (residual(query, moved) - r) / (moved[i] - x[i]);
      }
      const Vector gradient = J.transpose() * r;
      Eigen::Matrix<double, kSearched, kSearched> H = J.transpose() * J;
      Vector rhs = -gradient;
      for (int i = 0; i < kSearched; ++i) {
        const bool held =
            (x[i] <= lower_[i] && gradient[i] > 0) || (x[i] >= upper_[i] && gradient[i] < 0);
        if (held) {
          H.row(i).setZero();
          H.col(i).setZero();
          H(i, i) = 1.0;
          rhs[i] = 0.0;
        }
      }
      bool improved = false;
      while (!improved && damping < 1e12) {
        Eigen::Matrix<double, kSearched, kSearched> A = H;
        A.diagonal() += damping * (H.diagonal().array() + 1e-12).matrix();
        Vector next = x + A.ldlt().solve(rhs);
        next = next.cwiseMax(lower_).cwiseMin(upper_);
        const Eigen::Matrix<double, 6, 1> next_r = residual(query, next);
        if (next_r.squaredNorm() < cost) {
          x = next;
          r = next_r;
          cost = r.squaredNorm();
          damping = std::max(1e-9, damping / 4);
          improved = true;
        } else {
          damping *= 8;
        }
      }
      if (!improved) break;  // a local minimum (within the limits) above the tolerance
    }
    return x;
  }

  const ArmModel& model_;
  int grid_per_joint_;
  int seeds_per_quadrant_;
  int base_child_;
  Vector lower_, upper_;
  mutable std::vector<Eigen::Isometry3d> X_WL_;  // reused by every forward kinematics call
};

/// The floor guard's rule read from the URDF (<braccio:floor_guard>), computed here from the
/// link poses alone: every box corner of every link not exempt, and the gripper centre, at or
/// above table_z + margin. Throws on a shape other than a box on a guarded link (the arm has
/// none; a new one needs its own lowest point here).
inline bool clear_of_floor(const ArmModel& model, const JointPositions& q) {
  const FloorGuardSpec& guard = model.floor_guard();
  const double allowed = guard.table_z + guard.margin;
  const std::vector<Eigen::Isometry3d> X_WL = forward_kinematics(model, q);
  if (!(X_WL[static_cast<size_t>(model.gripper_centre_link())].translation().z() >= allowed)) {
    return false;
  }
  for (size_t link = 0; link < model.links().size(); ++link) {
    const auto& exempt = guard.exempt_links;
    if (std::find(exempt.begin(), exempt.end(), static_cast<int>(link)) != exempt.end()) continue;
    for (const Shape& shape : model.links()[link].shapes) {
      if (shape.kind != Shape::Kind::kBox) {
        throw std::logic_error("clear_of_floor: a guarded link with a shape that is not a box");
      }
      const Eigen::Isometry3d X_WS = X_WL[link] * shape.X_LS;
      for (int corner = 0; corner < 8; ++corner) {
        const Eigen::Vector3d offset((corner & 1 ? 0.5 : -0.5) * shape.box_size.x(),
                                     (corner & 2 ? 0.5 : -0.5) * shape.box_size.y(),
                                     (corner & 4 ? 0.5 : -0.5) * shape.box_size.z());
        if (!((X_WS * offset).z() >= allowed)) return false;
      }
    }
  }
  return true;
}

/// A pose that reaches the target's position and clears the floor guard, searched at every
/// approach angle on a grid of step_deg (the poses reaching a point form one-parameter
/// families; the approach angle walks along them). Empty if none on that grid.
inline std::optional<JointPositions> find_clear_of_floor(const ArmModel& model,
                                                         const FkReachOracle& oracle,
                                                         ReachQuery query, double step_deg) {
  const int steps = static_cast<int>(std::lround(360.0 / step_deg));
  for (int k = 0; k < steps; ++k) {
    query.approach_angle = deg_to_rad(-180.0 + k * step_deg);
    std::optional<JointPositions> clear;
    oracle.for_each_solution(query, [&](const JointPositions& q, double error) {
      if (error < FkReachOracle::kTolerance && clear_of_floor(model, q)) clear = q;
      return clear.has_value();
    });
    if (clear) return clear;
  }
  return std::nullopt;
}

}  // namespace braccio::model::testing
