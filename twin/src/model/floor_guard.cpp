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
  int worst_link = -1;
  double worst_z = allowed;
  const auto consider = [&](int link, double z) {
    if (z < worst_z || (std::isnan(z) && worst_link < 0)) {
      worst_z = z;
      worst_link = link;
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
  if (worst_link < 0) return std::nullopt;

  FloorViolation violation;
  violation.link = worst_link;
  violation.lowest_z = worst_z;
  violation.allowed_z = allowed;
  char text[200];
  std::snprintf(text, sizeof text,
                "%s would reach z = %.2f mm; the floor guard keeps the arm at or above "
                "z = %.2f mm (table %.2f mm + margin %.2f mm)",
                model.links()[static_cast<size_t>(worst_link)].name.c_str(), m_to_mm(worst_z),
                m_to_mm(allowed), m_to_mm(guard.table_z), m_to_mm(guard.margin));
  violation.message = text;
  return violation;
}

std::optional<FloorViolation> check_floor(const ArmModel& model, const JointPositions& q) {
  return check_floor(model, forward_kinematics(model, q));
}

}  // namespace braccio::model
