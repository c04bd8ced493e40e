#include "braccio/model/workspace.hpp"

#include <cmath>
#include <cstdio>

#include "braccio/model/units.hpp"

namespace braccio::model {
namespace {

std::string format_point(const Eigen::Vector3d& p) {
  char text[96];
  std::snprintf(text, sizeof text, "(%.6g, %.6g, %.6g) mm", m_to_mm(p.x()), m_to_mm(p.y()),
                m_to_mm(p.z()));
  return text;
}

std::string format_mm(double metres) {
  char text[32];
  std::snprintf(text, sizeof text, "%.6g mm", m_to_mm(metres));
  return text;
}

}  // namespace

// Rounding slack so that the lab report's points on the boundary (r = 400 mm) count as inside.
constexpr double kSlack = 1e-12;

bool inside_workspace(const Workspace& workspace, const Eigen::Vector3d& p_W) {
  if (!p_W.allFinite() || p_W.z() < -kSlack || p_W.norm() > workspace.radius + kSlack) return false;
  return !(std::sqrt(p_W.x() * p_W.x() + p_W.y() * p_W.y()) < workspace.cylinder_radius - kSlack &&
           p_W.z() < workspace.cylinder_height - kSlack);
}

std::optional<std::string> workspace_violation(const Workspace& workspace,
                                               const Eigen::Vector3d& p_W) {
  if (inside_workspace(workspace, p_W)) return std::nullopt;
  const auto where = [&] { return "target " + format_point(p_W); };  // built only on failure
  if (!p_W.allFinite()) return where() + " is not a finite point";
  if (p_W.z() < -kSlack) return where() + " is below the table (z must be >= 0 mm)";
  const double distance = p_W.norm();
  if (distance > workspace.radius + kSlack) {
    return where() + " is outside the workspace: " + format_mm(distance) +
           " from the base, the radius is " + format_mm(workspace.radius);
  }
  const double radial = std::hypot(p_W.x(), p_W.y());
  if (radial < workspace.cylinder_radius - kSlack && p_W.z() < workspace.cylinder_height - kSlack) {
    return where() + " is inside the cylinder around the base (radius " +
           format_mm(workspace.cylinder_radius) + ", height " +
           format_mm(workspace.cylinder_height) + ") that the arm cannot reach";
  }
  return std::nullopt;
}

}  // namespace braccio::model
