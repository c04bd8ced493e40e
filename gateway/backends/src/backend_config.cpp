#include "braccio/backends/backend_config.hpp"

#include <cmath>
#include <cstdlib>

namespace braccio::gateway {

BackendConfig parse_backend_config(const ConfigReader& r, const YAML::Node& backend,
                                   const std::filesystem::path& base_dir) {
  BackendConfig c;
  c.twin.scene = BRACCIO_DEFAULT_SCENE;
  if (!backend || backend.IsNull()) return c;
  r.only_keys(backend, "backend.", {"kind", "twin"});
  const std::string kind = r.text_or(backend, "kind", "backend.", "twin");
  if (kind == "twin") {
    c.kind = BackendKind::kTwin;
  } else if (kind == "mega") {
    c.kind = BackendKind::kMega;
  } else {
    r.fail("backend.kind", "'" + kind + "' is not a backend: use twin or mega");
  }
  if (const YAML::Node twin = r.section(backend, "twin", "backend.")) {
    c.twin = parse_twin_config(r, twin, base_dir);
  }
  return c;
}

TwinBackendConfig parse_twin_config(const ConfigReader& r, const YAML::Node& twin,
                                    const std::filesystem::path& base_dir) {
  TwinBackendConfig c;
  c.scene = BRACCIO_DEFAULT_SCENE;
  if (!twin || twin.IsNull()) return c;
  const std::string path = "backend.twin.";
  if (twin["urdf"]) {
    r.fail(path + "urdf",
           "the arm's URDF is shared by every backend and the planner: give it as arm.urdf");
  }
  r.only_keys(twin, path, {"scene", "pacing"});
  if (twin["scene"]) {
    const std::filesystem::path p(r.text(twin, "scene", path));
    c.scene = p.is_absolute() ? p : (base_dir / p).lexically_normal();
  }
  if (twin["pacing"]) {
    const std::string p = r.text(twin, "pacing", path);
    if (p == "max") {
      c.pacing = 0.0;
    } else if (p == "realtime") {
      c.pacing = 1.0;
    } else {
      char* end = nullptr;
      const double f = std::strtod(p.c_str(), &end);
      if (end == p.c_str() || *end != '\0' || !std::isfinite(f) || f < 0.01 || f > 1000.0) {
        r.fail(path + "pacing",
               "'" + p + "' is not a pacing: use realtime, max, or a speed factor 0.01..1000");
      }
      c.pacing = f;
    }
  }
  return c;
}

}  // namespace braccio::gateway
