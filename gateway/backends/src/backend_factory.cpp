#include "braccio/backends/backend_factory.hpp"

#include "braccio/backends/mega/mega_backend.hpp"
#include "braccio/backends/twin/twin_backend.hpp"
#include "braccio/sim/scene.hpp"

namespace braccio::gateway {

std::unique_ptr<Backend> make_backend(const BackendConfig& config, const model::ArmModel& model) {
  // A scene that cannot be read is the config's error: named with the key that gave it.
  const char* key = config.kind == BackendKind::kTwin ? "backend.twin.scene"
                                                      : "backend.mega (emulator.scene, cell_scene)";
  try {
    switch (config.kind) {
      case BackendKind::kTwin:
        return std::make_unique<TwinBackend>(model, config.twin);
      case BackendKind::kMega:
        return std::make_unique<MegaBackend>(model, config.mega);
    }
  } catch (const sim::SceneError& e) {
    throw ConfigError(std::string(key) + ": " + e.what());
  } catch (const model::ModelError& e) {  // the scene's arm.servo_offsets_deg past the URDF's
    throw ConfigError(std::string(key) + ": " + e.what());
  }
  throw ConfigError("backend.kind: not a backend this build can make");
}

}  // namespace braccio::gateway
