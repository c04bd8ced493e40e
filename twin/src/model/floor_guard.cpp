#include "braccio/model/floor_guard.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "braccio/model/forward_kinematics.hpp"
#include "braccio/model/units.hpp"

namespace braccio::model {

double lowest_point_z(const Shape& shape, const Eigen::Isometry3d& X_WS) {
  const double centre_z = X_WS.translation().z();
  const auto& R = X_WS.linear();
  switch (shape.kind) {
    case Shape::Kind::kBox: {
      double reach = 0.0;  // half extents projected on world z
      for (int i = 0; i < 3; ++i) reach += std::abs(R(2, i)) * 0.5 * shape.box_size[i];
      return centre_z - reach;
    }
    case Shape::Kind::kCylinder: {
      const double axis_z = std::abs(R(2, 2));
      const double across = std::sqrt(std::max(0.0, 1.0 - axis_z * axis_z));
      return centre_z - axis_z * 0.5 * shape.length - across * shape.radius;
    }
    case Shape::Kind::kSphere:
      return centre_z - shape.radius;
  }
  return centre_z;
}

std::optional<FloorViolation> check_floor(const ArmModel& model,
                                          const std::vector<Eigen::Isometry3d>& X_WL) {
  const FloorGuardSpec& guard = model.floor_guard();
  const double allowed = guard.table_z + guard.margin;
  // Lowest point of each link that is under the allowed height (NaN counts as under).
  std::vector<std::pair<double, int>> under;
  const auto consider = [&](int link, double z) {
    if (!(z >= allowed)) {
      const auto same = std::find_if(under.begin(), under.end(),
                                     [&](const auto& entry) { return entry.second == link; });
      if (same == under.end()) {
        under.emplace_back(z, link);
      } else if (z < same->first) {
        same->first = z;
      }
    }
  };
  for (size_t i = 0; i < model.links().size(); ++i) {
    const int link = static_cast<int>(i);
    if (std::find(guard.exempt_links.begin(), guard.exempt_links.end(), link) !=
        guard.exempt_links.end()) {
      continue;
    }
    for (const Shape& shape : model.links()[i].shapes) {
      consider(link, lowest_point_z(shape, X_WL[i] * shape.X_LS));
    }
  }
  const int centre = model.gripper_centre_link();
  consider(centre, X_WL[static_cast<size_t>(centre)].translation().z());
  if (under.empty()) return std::nullopt;
  // NaN first (a pose that is not a pose), then lowest first.
  std::sort(under.begin(), under.end(), [](const auto& a, const auto& b) {
    return std::isnan(a.first) != std::isnan(b.first) ? std::isnan(a.first) : a.first < b.first;
  });

  FloorViolation violation;
  violation.link = under.front().second;
  violation.lowest_z = under.front().first;
  violation.allowed_z = allowed;
  std::string also;
  for (const auto& [z, link] : under) {
    violation.links.push_back(link);
    if (link != violation.link) {
      also += (also.empty() ? " (also " : ", ") + model.links()[static_cast<size_t>(link)].name;
    }
  }
  if (!also.empty()) also += ")";
  char text[200];
  std::snprintf(text, sizeof text,
                " would reach z = %.2f mm; the floor guard keeps the arm at or above "
                "z = %.2f mm (table %.2f mm + margin %.2f mm)",
                m_to_mm(violation.lowest_z), m_to_mm(allowed), m_to_mm(guard.table_z),
                m_to_mm(guard.margin));
  violation.message = model.links()[static_cast<size_t>(violation.link)].name + also + text;
  return violation;
}

std::optional<FloorViolation> check_floor(const ArmModel& model, const JointPositions& q) {
  thread_local std::vector<Eigen::Isometry3d> X_WL;  // reused: IK checks many candidate poses
  forward_kinematics(model, q, X_WL);
  return check_floor(model, X_WL);
}

}  // namespace braccio::model
