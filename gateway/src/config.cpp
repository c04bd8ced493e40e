#include "braccio/gateway/config.hpp"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <fstream>
#include <sstream>

namespace braccio::gateway {
namespace {

[[noreturn]] void fail(std::string_view source, std::string_view key, std::string_view what) {
  throw ConfigError(std::string(source) + ": " + std::string(key) + ": " + std::string(what));
}

template <class T>
T get(const YAML::Node& node, std::string_view source, std::string_view key, T fallback) {
  if (!node) return fallback;
  try {
    return node.as<T>();
  } catch (const YAML::Exception&) {
    fail(source, key, "cannot read '" + YAML::Dump(node) + "' as the expected type");
  }
}

double positive(const YAML::Node& node, std::string_view source, std::string_view key,
                double fallback) {
  const double v = get<double>(node, source, key, fallback);
  if (!std::isfinite(v) || v <= 0.0) fail(source, key, "must be a positive number");
  return v;
}

std::filesystem::path resolve(const std::filesystem::path& base, const std::string& p) {
  std::filesystem::path path(p);
  return path.is_absolute() ? path : (base / path).lexically_normal();
}

}  // namespace

Config parse_config(std::string_view yaml, const std::filesystem::path& base_dir,
                    std::string_view source_name) {
  Config c;
  c.source = std::string(source_name);
  c.twin.urdf = BRACCIO_DEFAULT_URDF;
  c.twin.scene = BRACCIO_DEFAULT_SCENE;
  YAML::Node root;
  try {
    root = YAML::Load(std::string(yaml));
  } catch (const YAML::Exception& e) {
    fail(source_name, "(file)", std::string("not valid YAML: ") + e.what());
  }
  if (!root || root.IsNull()) return c;
  if (!root.IsMap()) fail(source_name, "(file)", "expected a mapping at the top level");
  const std::string_view s = source_name;

  if (const YAML::Node listen = root["listen"]) {
    c.listen_address = get<std::string>(listen["address"], s, "listen.address", c.listen_address);
    const int port = get<int>(listen["port"], s, "listen.port", c.port);
    if (port < 0 || port > 65535) fail(s, "listen.port", "must be 0..65535 (0 = any free port)");
    c.port = static_cast<std::uint16_t>(port);
  }
  if (const YAML::Node auth = root["auth"]) {
    c.token = get<std::string>(auth["token"], s, "auth.token", "");
  }
  if (const YAML::Node log = root["log"]) {
    c.log_level = get<std::string>(log["level"], s, "log.level", c.log_level);
    static const char* levels[] = {"trace", "debug", "info", "warn", "error", "critical", "off"};
    bool ok = false;
    for (const char* l : levels) ok = ok || c.log_level == l;
    if (!ok) fail(s, "log.level", "must be one of trace, debug, info, warn, error, critical, off");
  }
  if (const YAML::Node backend = root["backend"]) {
    const std::string kind = get<std::string>(backend["kind"], s, "backend.kind", "twin");
    if (kind == "twin") {
      c.backend = BackendType::kTwin;
    } else if (kind == "mega") {
      c.backend = BackendType::kMega;
    } else {
      fail(s, "backend.kind", "'" + kind + "' is not a backend: use twin or mega");
    }
    if (const YAML::Node twin = backend["twin"]) {
      if (twin["urdf"])
        c.twin.urdf = resolve(base_dir, get<std::string>(twin["urdf"], s, "backend.twin.urdf", ""));
      if (twin["scene"])
        c.twin.scene =
            resolve(base_dir, get<std::string>(twin["scene"], s, "backend.twin.scene", ""));
      if (const YAML::Node pacing = twin["pacing"]) {
        const std::string p = get<std::string>(pacing, s, "backend.twin.pacing", "realtime");
        if (p == "max") {
          c.twin.speed = 0.0;
        } else if (p == "realtime") {
          c.twin.speed = 1.0;
        } else {
          char* end = nullptr;
          const double f = std::strtod(p.c_str(), &end);
          if (end == p.c_str() || *end != '\0' || !std::isfinite(f) || f <= 0.0) {
            fail(s, "backend.twin.pacing",
                 "'" + p + "' is not a pacing: use realtime, max, or a positive speed factor");
          }
          c.twin.speed = f;
        }
      }
    }
  }
  if (const YAML::Node l = root["limits"]) {
    LimitsConfig& m = c.limits;
    m.max_queue_depth =
        get<std::uint32_t>(l["max_queue_depth"], s, "limits.max_queue_depth", m.max_queue_depth);
    m.max_frame_bytes =
        get<std::uint32_t>(l["max_frame_bytes"], s, "limits.max_frame_bytes", m.max_frame_bytes);
    if (m.max_frame_bytes < 64) fail(s, "limits.max_frame_bytes", "must be at least 64");
    m.max_pending_events = get<std::uint32_t>(l["max_pending_events"], s,
                                              "limits.max_pending_events", m.max_pending_events);
    if (m.max_pending_events < 1) fail(s, "limits.max_pending_events", "must be at least 1");
    m.slow_client_grace_s =
        positive(l["slow_client_grace_s"], s, "limits.slow_client_grace_s", m.slow_client_grace_s);
    if (l["accel_deg_s2"]) {
      m.accel_deg_s2 = get<double>(l["accel_deg_s2"], s, "limits.accel_deg_s2", m.accel_deg_s2);
      if (!(m.accel_deg_s2 >= 0.0) || !std::isfinite(m.accel_deg_s2)) {
        fail(s, "limits.accel_deg_s2",
             "must be 0 (the servos' own) or a positive number of deg/s^2");
      }
    }
    m.default_speed_fraction = positive(l["default_speed_fraction"], s,
                                        "limits.default_speed_fraction", m.default_speed_fraction);
    if (m.default_speed_fraction > 1.0)
      fail(s, "limits.default_speed_fraction", "must be in (0, 1]");
    m.max_trajectory_waypoints =
        get<std::uint32_t>(l["max_trajectory_waypoints"], s, "limits.max_trajectory_waypoints",
                           m.max_trajectory_waypoints);
    m.max_trajectory_samples = get<std::uint32_t>(
        l["max_trajectory_samples"], s, "limits.max_trajectory_samples", m.max_trajectory_samples);
    m.job_history = get<std::uint32_t>(l["job_history"], s, "limits.job_history", m.job_history);
  }
  return c;
}

Config load_config(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) throw ConfigError(path.string() + ": cannot open the config file");
  std::stringstream ss;
  ss << in.rdbuf();
  return parse_config(ss.str(), path.parent_path(), path.string());
}

}  // namespace braccio::gateway
