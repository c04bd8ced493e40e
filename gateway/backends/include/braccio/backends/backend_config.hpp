#pragma once
// The backend: section of the gateway's config. `kind` picks the backend; each backend parses
// its own subsection (backend.twin, backend.mega), and every error names the file and the key.

#include <filesystem>
#include <stdexcept>

#include "braccio/backends/backend.hpp"
#include "braccio/backends/mega/mega_config.hpp"
#include "braccio/backends/twin/twin_config.hpp"
#include "braccio/common/yaml_reader.hpp"

namespace braccio::gateway {

/// A config file that cannot be used: "<file>: <key>: <what is wrong and what is allowed>".
class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

using ConfigReader = YamlReader<ConfigError>;

struct BackendConfig {
  BackendKind kind = BackendKind::kTwin;
  TwinBackendConfig twin;
  MegaBackendConfig mega;
};

/// Reads `backend:` (a null node gives the defaults). Paths are relative to `base_dir`.
BackendConfig parse_backend_config(const ConfigReader& reader, const YAML::Node& backend,
                                   const std::filesystem::path& base_dir);

/// Makes `scene` (absolute) the cell in a `backend:` tree before it is read: the twin's scene;
/// on the Mega, cell_scene (the preflight's and the shadow twin's) and, where the emulator has
/// physics behind it, the emulator's scene. `backend` must be a map (or null: the twin).
void set_cell_scene(YAML::Node backend, const std::filesystem::path& scene);

/// Reads `backend.mega:` (called by parse_backend_config): `device`, or `emulator` with its
/// optional `program` and `elf`; exactly one of the two.
MegaBackendConfig parse_mega_config(const ConfigReader& reader, const YAML::Node& mega,
                                    const std::filesystem::path& base_dir);

/// Reads `backend.twin:` (called by parse_backend_config).
TwinBackendConfig parse_twin_config(const ConfigReader& reader, const YAML::Node& twin,
                                    const std::filesystem::path& base_dir);

}  // namespace braccio::gateway
