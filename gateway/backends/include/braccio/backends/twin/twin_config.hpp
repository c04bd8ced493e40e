#pragma once
// The twin's section of the gateway's config (backend.twin), parsed by the twin's own code.

#include <filesystem>

namespace braccio::gateway {

struct TwinBackendConfig {
  std::filesystem::path scene;  // default: the build's braccio::build_paths::scene()
  /// While setpoints are queued: 0 = as fast as the CPU allows ("max"), else sim seconds per
  /// wall second ("realtime" = 1). An idle twin always runs at wall-clock pace.
  double pacing = 1.0;
};

}  // namespace braccio::gateway
