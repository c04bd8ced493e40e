#pragma once
// Points and brute-force references shared by the IK tests.

#include <cmath>
#include <optional>
#include <vector>

#include "braccio/model/inverse_kinematics.hpp"
#include "braccio/model/units.hpp"

namespace braccio::model::testing {

/// AD's makeWS(400, 120, 220) (+functions/makeWS.m): MATLAB's sphere(10) grid (11 x 11,
/// azimuth -180..180 and elevation -90..90 in steps of 36 and 18 degrees) on shells of radius
/// 1, 101, 201, 301 and 400 mm, keeping z >= 0 and the points outside the base's cylinder.
inline std::vector<Eigen::Vector3d> make_ws_points() {
  std::vector<Eigen::Vector3d> points;
  for (double radius : {1.0, 101.0, 201.0, 301.0, 400.0}) {
    for (int i = 0; i <= 10; ++i) {    // elevation
      for (int j = 0; j <= 10; ++j) {  // azimuth
        const double elevation = (-10 + 2 * i) / 10.0 * kPi / 2;
        const double azimuth = (-10 + 2 * j) / 10.0 * kPi;
        const Eigen::Vector3d p =
            radius * Eigen::Vector3d(std::cos(elevation) * std::cos(azimuth),
                                     std::cos(elevation) * std::sin(azimuth), std::sin(elevation));
        const bool in_cylinder = std::hypot(p.x(), p.y()) < 120.0 && p.z() < 220.0;
        if (p.z() >= 0 && !in_cylinder) points.push_back(p * 1e-3);
      }
    }
  }
  return points;
}

/// Smallest |phi - (-90 deg)| over a dense grid of approach angles (step in degrees) at which
/// either branch has a solution; empty if the grid finds none.
inline std::optional<double> dense_best_distance_from_down(const ArmModel& model,
                                                           const Eigen::Vector3d& p,
                                                           double step_deg) {
  std::optional<double> best;
  const int steps = static_cast<int>(std::lround(360.0 / step_deg));
  for (int k = 0; k < steps; ++k) {
    const double phi = deg_to_rad(-180.0 + k * step_deg);
    for (ElbowBranch branch : {ElbowBranch::kLabReport, ElbowBranch::kMirror}) {
      if (solve_at_approach_angle(model, p, phi, branch)) {
        const double distance = std::abs(std::remainder(phi + kPi / 2, 2 * kPi));
        if (!best || distance < *best) best = distance;
      }
    }
  }
  return best;
}

/// The lab report's sweep done literally: phi = -360..360 degrees, the lab report's branch then
/// mirror.
inline std::optional<IkSolution> literal_lab_report_sweep(const ArmModel& model,
                                                          const Eigen::Vector3d& p) {
  for (int degree = -360; degree <= 360; ++degree) {
    for (ElbowBranch branch : {ElbowBranch::kLabReport, ElbowBranch::kMirror}) {
      const auto solution = solve_at_approach_angle(model, p, deg_to_rad(degree), branch);
      if (solution && std::abs(solution->approach_angle - deg_to_rad(degree)) < 1e-6) {
        return solution;
      }
    }
  }
  return std::nullopt;
}

}  // namespace braccio::model::testing
