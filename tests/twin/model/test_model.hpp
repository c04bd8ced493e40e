#pragma once
// The arm model every model test uses: assets/braccio.urdf, loaded once.

#include "braccio/common/build_paths.hpp"
#include "braccio/model/arm_model.hpp"

namespace braccio::model::testing {

inline const ArmModel& braccio() {
  static const ArmModel model = ArmModel::load(braccio::build_paths::urdf());
  return model;
}

/// Millimetres to metres for a point.
inline Eigen::Vector3d mm(double x, double y, double z) { return Eigen::Vector3d(x, y, z) * 1e-3; }

}  // namespace braccio::model::testing
