#include "braccio/backends/backend_factory.hpp"

#include "braccio/backends/mega/mega_backend.hpp"
#include "braccio/backends/twin/twin_backend.hpp"

namespace braccio::gateway {

std::unique_ptr<Backend> make_backend(const BackendConfig& config, const model::ArmModel& model) {
  switch (config.kind) {
    case BackendKind::kTwin:
      return std::make_unique<TwinBackend>(model, config.twin);
    case BackendKind::kMega:
      return std::make_unique<MegaBackend>(model, config.mega);
  }
  throw ConfigError("backend.kind: not a backend this build can make");
}

}  // namespace braccio::gateway
