#include "braccio/backends/backend_config.hpp"
#include "braccio/common/build_paths.hpp"

#include <cmath>
#include <cstdlib>

namespace braccio::gateway {
namespace {

bool flag_or(const ConfigReader& r, const YAML::Node& node, const std::string& key,
             const std::string& path, bool fallback) {
  const YAML::Node value = r.at(node, key, path);
  if (!value) return fallback;
  const std::string text = value.IsScalar() ? value.Scalar() : YAML::Dump(value);
  if (text == "true") return true;
  if (text == "false") return false;
  r.fail(path + key, "expected true or false, got '" + text + "'");
}

}  // namespace

BackendConfig parse_backend_config(const ConfigReader& r, const YAML::Node& backend,
                                   const std::filesystem::path& base_dir) {
  BackendConfig c;
  c.twin.scene = braccio::build_paths::scene();
  if (!backend || backend.IsNull()) return c;
  r.only_keys(backend, "backend.", {"kind", "twin", "mega"});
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
  const YAML::Node mega = r.section(backend, "mega", "backend.");
  if (c.kind == BackendKind::kMega) {
    if (!mega)
      r.fail("backend.mega", "missing: give mega: {device: /dev/ttyACM0} (or emulator: {})");
    c.mega = parse_mega_config(r, mega, base_dir);
  } else if (mega) {
    c.mega = parse_mega_config(r, mega, base_dir);  // checked even when unused: no typo waits
  }
  return c;
}

void set_cell_scene(YAML::Node backend, const std::filesystem::path& scene) {
  const YAML::Node kind = backend["kind"];
  if (!kind || (kind.IsScalar() && kind.Scalar() == "twin")) {
    backend["twin"]["scene"] = scene.string();
    return;
  }
  YAML::Node mega = backend["mega"];
  if (!mega.IsMap()) return;  // the reader then says what is missing
  mega["cell_scene"] = scene.string();
  YAML::Node emulator = mega["emulator"];
  if (emulator.IsMap() && emulator["scene"]) emulator["scene"] = scene.string();
}

MegaBackendConfig parse_mega_config(const ConfigReader& r, const YAML::Node& mega,
                                    const std::filesystem::path& base_dir) {
  const std::string path = "backend.mega.";
  r.only_keys(mega, path, {"device", "emulator", "preflight", "cell_scene", "shadow"});
  MegaBackendConfig c;
  c.preflight = flag_or(r, mega, "preflight", path, true);
  c.shadow = flag_or(r, mega, "shadow", path, true);
  if (r.at(mega, "cell_scene", path)) {
    const std::filesystem::path p(r.text(mega, "cell_scene", path));
    c.cell_scene = p == "default"    ? braccio::build_paths::scene()
                   : p.is_absolute() ? p
                                     : (base_dir / p).lexically_normal();
    if (!std::filesystem::is_regular_file(c.cell_scene)) {
      r.fail(path + "cell_scene", "expected a scene file (assets/scenes/*.yaml) or default, " +
                                      c.cell_scene.string() + " is none");
    }
  }
  const bool device = r.at(mega, "device", path).IsDefined();
  const bool emulator = r.at(mega, "emulator", path).IsDefined();
  if (device == emulator) {
    r.fail("backend.mega", device ? "give device or emulator, not both"
                                  : "missing device: the Mega's serial port (/dev/ttyACM0), or "
                                    "emulator: {} for the firmware in simavr");
  }
  if (device) {
    c.device = r.text(mega, "device", path);
    if (c.device.empty()) r.fail(path + "device", "expected a serial device path, got ''");
    return c;
  }
  const YAML::Node e = r.section(mega, "emulator", path);
  const std::string epath = path + "emulator.";
  r.only_keys(e, epath, {"program", "elf", "record", "corrupt_rate", "drop_rate", "scene"});
  MegaEmulatorConfig emu;
  auto resolve = [&](const std::string& key) {
    const std::filesystem::path p(r.text(e, key, epath));
    return p.is_absolute() ? p : (base_dir / p).lexically_normal();
  };
  emu.program = r.at(e, "program", epath) ? resolve("program") : braccio::build_paths::mega_sim();
  if (r.at(e, "elf", epath)) emu.elf = resolve("elf");
  if (r.at(e, "record", epath)) emu.record = resolve("record");
  if (r.at(e, "scene", epath)) {
    // `default`: the repository's default scene, as `program` defaults to the build's emulator.
    emu.scene =
        r.text(e, "scene", epath) == "default" ? braccio::build_paths::scene() : resolve("scene");
    if (!std::filesystem::is_regular_file(emu.scene)) {
      r.fail(epath + "scene",
             "expected a scene file (assets/scenes/*.yaml), " + emu.scene.string() + " is none");
    }
  }
  for (auto [key, rate] :
       {std::pair{"corrupt_rate", &emu.corrupt_rate}, std::pair{"drop_rate", &emu.drop_rate}}) {
    *rate = r.number_or(e, key, epath, 0.0);
    if (*rate < 0.0 || *rate > 0.1) {
      r.fail(epath + key,
             "expected a fraction of the link's bytes 0..0.1, got " + std::to_string(*rate));
    }
  }
  if (emu.program.empty()) {
    r.fail(epath + "program",
           "this build has no braccio-mega-sim (it needs gcc-avr and libsimavr-dev): give its "
           "path");
  }
  c.emulator = emu;
  return c;
}

TwinBackendConfig parse_twin_config(const ConfigReader& r, const YAML::Node& twin,
                                    const std::filesystem::path& base_dir) {
  TwinBackendConfig c;
  c.scene = braccio::build_paths::scene();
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
