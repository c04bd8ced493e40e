#pragma once
// solve_ik against fk_reach_oracle.hpp: the agreement check and the targets it is made on,
// shared by the fast test (a few targets) and the slow sweep (many).

#include <gtest/gtest.h>

#include <cstdio>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "braccio/model/inverse_kinematics.hpp"
#include "braccio/model/workspace.hpp"
#include "fk_reach_oracle.hpp"
#include "test_model.hpp"

namespace braccio::model::testing {

/// The IK on kinematics alone: no workspace (a policy on top of the arm) and no floor guard.
inline IkResult solve_kinematics(const Eigen::Vector3d& p,
                                 std::optional<double> approach_angle = std::nullopt) {
  IkRequest request;
  request.p_WG = p;
  request.strategy = approach_angle ? IkStrategy::kGivenApproach : IkStrategy::kTopDown;
  request.approach_angle = approach_angle.value_or(0.0);
  request.check_workspace = false;
  request.check_floor = false;
  return solve_ik(braccio(), request);
}

inline std::string describe(const Eigen::Vector3d& p, std::optional<double> approach_angle) {
  char text[128];
  std::snprintf(text, sizeof text, "(%.6f, %.6f, %.6f) mm", m_to_mm(p.x()), m_to_mm(p.y()),
                m_to_mm(p.z()));
  std::string where = text;
  if (approach_angle) {
    std::snprintf(text, sizeof text, " at phi %.6f deg", rad_to_deg(*approach_angle));
    where += text;
  }
  return where;
}

/// Expects the IK and the oracle to agree at p (and phi): both find a pose or neither does.
/// Returns whether the IK solved it.
inline bool expect_agreement(const FkReachOracle& oracle, const Eigen::Vector3d& p,
                             std::optional<double> approach_angle = std::nullopt) {
  const IkResult ik = solve_kinematics(p, approach_angle);
  ReachQuery query;
  query.p_WG = p;
  query.approach_angle = approach_angle;
  const Reach reach = oracle.find(query);
  if (ik) {
    EXPECT_TRUE(reach.q) << "the IK solves " << describe(p, approach_angle)
                         << " but the oracle finds no pose within the limits (closest "
                         << m_to_mm(reach.best_error) << " mm)";
  } else {
    const JointPositions q = reach.q.value_or(JointPositions::Zero());
    EXPECT_FALSE(reach.q) << "the IK refuses " << describe(p, approach_angle) << " ("
                          << ik.error().message << ") but the oracle reaches it with joints "
                          << q.transpose() << " rad";
  }
  return ik.has_value();
}

/// Random points within `band` (metres) of the lab workspace's surfaces: the hemisphere, the
/// cylinder's wall and lid, the table.
inline std::vector<Eigen::Vector3d> points_near_workspace_surfaces(int count, uint64_t seed,
                                                                   double band) {
  const Workspace& ws = braccio().workspace();
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0), offset(-band, band);
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < count; ++i) {
    const double azimuth = 2 * kPi * unit(rng);
    const Eigen::Vector3d radial(std::cos(azimuth), std::sin(azimuth), 0.0);
    switch (i % 4) {
      case 0: {  // the hemisphere
        const double elevation = std::asin(unit(rng));
        points.push_back(
            (ws.radius + offset(rng)) *
            (std::cos(elevation) * radial + std::sin(elevation) * Eigen::Vector3d::UnitZ()));
        break;
      }
      case 1:  // the cylinder's wall
        points.push_back((ws.cylinder_radius + offset(rng)) * radial +
                         unit(rng) * ws.cylinder_height * Eigen::Vector3d::UnitZ());
        break;
      case 2:  // its lid
        points.push_back(unit(rng) * ws.cylinder_radius * radial +
                         (ws.cylinder_height + offset(rng)) * Eigen::Vector3d::UnitZ());
        break;
      default:  // the table
        points.push_back((ws.cylinder_radius + unit(rng) * (ws.radius - ws.cylinder_radius)) *
                             radial +
                         offset(rng) * Eigen::Vector3d::UnitZ());
        break;
    }
  }
  return points;
}

/// Points at each offset (metres) either side of every place where the IK's answer changes
/// along random rays from the shoulder axis, found by bisection on the IK. The IK only places
/// them; the oracle judges both sides, so an edge the IK puts in the wrong place shows.
inline std::vector<Eigen::Vector3d> points_across_reach_edges(const ArmModel& model, int rays,
                                                              uint64_t seed,
                                                              const std::vector<double>& offsets) {
  const Eigen::Vector3d shoulder =
      forward_kinematics(
          model, model.home())[static_cast<size_t>(model.actuated_joint(kShoulder).child_link)]
          .translation();
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::vector<Eigen::Vector3d> points;
  for (int ray = 0; ray < rays; ++ray) {
    const double azimuth = 2 * kPi * unit(rng);
    const double elevation = std::asin(2 * unit(rng) - 1);
    const Eigen::Vector3d direction(std::cos(elevation) * std::cos(azimuth),
                                    std::cos(elevation) * std::sin(azimuth), std::sin(elevation));
    const auto solved = [&](double t) {
      return solve_kinematics(shoulder + t * direction).has_value();
    };
    constexpr double kStep = 0.002, kFarthest = 0.47;
    bool before = solved(0.0);
    for (double t = kStep; t <= kFarthest; t += kStep) {
      const bool now = solved(t);
      if (now == before) continue;
      double lo = t - kStep, hi = t;  // solved(lo) == before, solved(hi) == now
      for (int i = 0; i < 50; ++i) {
        const double mid = 0.5 * (lo + hi);
        (solved(mid) == before ? lo : hi) = mid;
      }
      for (double offset : offsets) {
        points.push_back(shoulder + (lo - offset) * direction);
        points.push_back(shoulder + (hi + offset) * direction);
      }
      before = now;
    }
  }
  return points;
}

/// (target, phi) either side, by each offset (rad), of every end of the IK's feasible arcs of
/// approach angles, for random targets the IK solves: found on a 1-degree grid and bisected.
inline std::vector<std::pair<Eigen::Vector3d, double>> approaches_across_arc_ends(
    int targets, uint64_t seed, const std::vector<double>& offsets) {
  const Workspace& ws = braccio().workspace();
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> xy(-ws.radius, ws.radius), z(0.0, ws.radius);
  std::vector<std::pair<Eigen::Vector3d, double>> cases;
  for (int found = 0; found < targets;) {
    const Eigen::Vector3d p(xy(rng), xy(rng), z(rng));
    if (!inside_workspace(ws, p) || !solve_kinematics(p)) continue;
    ++found;
    const auto solved = [&](double phi) { return solve_kinematics(p, phi).has_value(); };
    bool before = solved(-kPi);
    for (int degree = -179; degree <= 180; ++degree) {
      const double phi = deg_to_rad(degree);
      const bool now = solved(phi);
      if (now == before) continue;
      double lo = phi - deg_to_rad(1.0), hi = phi;
      for (int i = 0; i < 50; ++i) {
        const double mid = 0.5 * (lo + hi);
        (solved(mid) == before ? lo : hi) = mid;
      }
      for (double offset : offsets) {
        cases.emplace_back(p, lo - offset);
        cases.emplace_back(p, hi + offset);
      }
      before = now;
    }
  }
  return cases;
}

}  // namespace braccio::model::testing
