#include "braccio/backends/backend_factory.hpp"

#include "braccio/backends/twin/twin_backend.hpp"

namespace braccio::gateway {

std::unique_ptr<Backend> make_backend(const BackendConfig& config, const model::ArmModel& model) {
  switch (config.kind) {
    case BackendKind::kTwin:
      return std::make_unique<TwinBackend>(model, config.twin);
    case BackendKind::kMega:
      break;
  }
  throw ConfigError(
      "backend.kind mega: the Mega backend is not part of this build yet (issue 9); use twin");
}

}  // namespace braccio::gateway
