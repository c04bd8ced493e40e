#pragma once
// The lab report's workspace check (chapter 2.2): inside the upper hemisphere of the workspace
// radius about the base's foot, and outside the cylinder about the base axis.

#include <Eigen/Core>
#include <optional>
#include <string>

#include "braccio/model/arm_model.hpp"

namespace braccio::model {

/// Why p_W (metres, world) is outside the workspace, in millimetres; empty if inside.
/// The boundary surfaces belong to the workspace (the lab report's makeWS puts points on them).
std::optional<std::string> workspace_violation(const Workspace& workspace,
                                               const Eigen::Vector3d& p_W);

bool inside_workspace(const Workspace& workspace, const Eigen::Vector3d& p_W);

}  // namespace braccio::model
