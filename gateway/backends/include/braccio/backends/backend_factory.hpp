#pragma once
// The one place a backend is chosen: the config's backend.kind, nowhere else.

#include <memory>

#include "braccio/backends/backend.hpp"
#include "braccio/backends/backend_config.hpp"

namespace braccio::gateway {

/// Builds the backend `config` names (not started). Throws ConfigError for a kind this build
/// cannot make, and the backend's own errors (sim::SceneError, ...) if it cannot be built. The
/// model must outlive the backend.
std::unique_ptr<Backend> make_backend(const BackendConfig& config, const model::ArmModel& model);

}  // namespace braccio::gateway
