#include "braccio/server/config.hpp"

#include <algorithm>
#include <boost/asio/ip/address.hpp>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <limits>
#include <sstream>

#include "braccio/api/protocol.hpp"
#include "braccio/common/build_paths.hpp"
#include "braccio/planning/planner.hpp"
#include "braccio/server/web_access.hpp"

namespace braccio::gateway {
namespace {

std::filesystem::path resolve(const std::filesystem::path& base, const std::string& p) {
  std::filesystem::path path(p);
  return path.is_absolute() ? path : (base / path).lexically_normal();
}

void read_limits(const ConfigReader& r, const YAML::Node& l, LimitsConfig& m) {
  const std::string p = "limits.";
  r.only_keys(
      l, p,
      {"max_queue_depth", "max_frame_bytes", "max_pending_events", "slow_client_grace_s",
       "accel_deg_s2", "default_speed_fraction", "max_trajectory_waypoints",
       "max_trajectory_samples", "job_history", "max_job_duration_s", "max_pending_bytes",
       "max_connections", "hello_timeout_s", "frame_timeout_s", "max_planning_s",
       "job_history_bytes", "unread_timeout_s", "max_total_pending_bytes", "place_tolerance_mm"});
  m.max_queue_depth = static_cast<std::uint32_t>(
      r.integer_or(l, "max_queue_depth", p, m.max_queue_depth, 1, 10000));
  // At most what braccio::Client reads (64 MiB).
  m.max_frame_bytes = static_cast<std::uint32_t>(
      r.integer_or(l, "max_frame_bytes", p, m.max_frame_bytes, 64, 64LL << 20));
  m.max_pending_events = static_cast<std::uint32_t>(
      r.integer_or(l, "max_pending_events", p, m.max_pending_events, 1, 1000000));
  m.slow_client_grace_s = r.positive_or(l, "slow_client_grace_s", p, m.slow_client_grace_s);
  if (m.slow_client_grace_s < 0.01 || m.slow_client_grace_s > 60.0)
    r.fail(p + "slow_client_grace_s", "must be 0.01..60 s");
  m.accel_deg_s2 = r.number_or(l, "accel_deg_s2", p, m.accel_deg_s2);
  if (m.accel_deg_s2 != 0.0 && !(m.accel_deg_s2 >= 1.0 && m.accel_deg_s2 <= 1e6))
    r.fail(p + "accel_deg_s2", "must be 0 (the servos' own) or 1..1000000 deg/s^2");
  m.default_speed_fraction =
      r.positive_or(l, "default_speed_fraction", p, m.default_speed_fraction);
  if (m.default_speed_fraction < Planner::kMinSpeedFraction || m.default_speed_fraction > 1.0)
    r.fail(p + "default_speed_fraction", "must be in [0.01, 1] (of the servos' rated speed)");
  m.max_job_duration_s = r.positive_or(l, "max_job_duration_s", p, m.max_job_duration_s);
  if (m.max_job_duration_s < 1.0 || m.max_job_duration_s > 3600.0)
    r.fail(p + "max_job_duration_s", "must be 1..3600 s");
  m.max_planning_s = r.positive_or(l, "max_planning_s", p, m.max_planning_s);
  if (m.max_planning_s < 0.1 || m.max_planning_s > 60.0)
    r.fail(p + "max_planning_s", "must be 0.1..60 s");
  m.place_tolerance_mm = r.positive_or(l, "place_tolerance_mm", p, m.place_tolerance_mm);
  if (m.place_tolerance_mm < 0.1 || m.place_tolerance_mm > 100.0)
    r.fail(p + "place_tolerance_mm", "must be 0.1..100 mm");
  // A trajectory needs one waypoint (a joint move alone) and two samples at the least.
  m.max_trajectory_waypoints = static_cast<std::uint32_t>(
      r.integer_or(l, "max_trajectory_waypoints", p, m.max_trajectory_waypoints, 1, 1000000));
  m.max_trajectory_samples = static_cast<std::uint32_t>(
      r.integer_or(l, "max_trajectory_samples", p, m.max_trajectory_samples, 2, 10000000));
  m.job_history =
      static_cast<std::uint32_t>(r.integer_or(l, "job_history", p, m.job_history, 0, 100000));
  m.job_history_bytes = static_cast<std::uint64_t>(
      r.integer_or(l, "job_history_bytes", p, static_cast<long long>(m.job_history_bytes),
                   1LL << 20, 1LL << 32));
  m.max_pending_bytes = static_cast<std::uint64_t>(r.integer_or(
      l, "max_pending_bytes", p, static_cast<long long>(m.max_pending_bytes), 65536, 1LL << 32));
  if (m.max_pending_bytes < 2ull * m.max_frame_bytes) {
    r.fail(p + "max_pending_bytes", "must be at least twice limits.max_frame_bytes (" +
                                        std::to_string(2ull * m.max_frame_bytes) +
                                        "): one answer may be as large as a request");
  }
  m.max_connections = static_cast<std::uint32_t>(
      r.integer_or(l, "max_connections", p, m.max_connections, 1, 1000000));
  m.hello_timeout_s = r.positive_or(l, "hello_timeout_s", p, m.hello_timeout_s);
  if (m.hello_timeout_s > 3600.0) r.fail(p + "hello_timeout_s", "must be at most 3600 s");
  m.frame_timeout_s = r.positive_or(l, "frame_timeout_s", p, m.frame_timeout_s);
  if (m.frame_timeout_s > 3600.0) r.fail(p + "frame_timeout_s", "must be at most 3600 s");
  m.unread_timeout_s = r.positive_or(l, "unread_timeout_s", p, m.unread_timeout_s);
  if (m.unread_timeout_s < 1.0 || m.unread_timeout_s > 3600.0)
    r.fail(p + "unread_timeout_s", "must be 1..3600 s");
  m.max_total_pending_bytes = static_cast<std::uint64_t>(
      r.integer_or(l, "max_total_pending_bytes", p,
                   static_cast<long long>(m.max_total_pending_bytes), 1LL << 20, 1LL << 40));
  if (m.max_total_pending_bytes < 2ull * m.max_frame_bytes) {
    r.fail(p + "max_total_pending_bytes", "must be at least twice limits.max_frame_bytes (" +
                                              std::to_string(2ull * m.max_frame_bytes) +
                                              "): one answer may be as large as a request");
  }
}

void read_auth(const ConfigReader& r, const YAML::Node& auth, Config& c) {
  const std::string p = "auth.";
  r.only_keys(auth, p, {"tokens", "token", "open"});
  c.auth_open = r.flag_or(auth, "open", p, c.auth_open);
  c.token = r.text_or(auth, "token", p, "");
  const YAML::Node list = r.at(auth, "tokens", p);
  if (list && !list.IsNull() && !list.IsSequence())
    r.fail(p + "tokens", "expected a list of {name, role, sha256}");
  if (!c.token.empty() && list && list.size() > 0)
    r.fail(p + "token",
           "give auth.tokens or the deprecated auth.token, not both: auth.token is one admin "
           "token; write it as {name: admin, role: admin, sha256: ...} in auth.tokens");
  for (std::size_t i = 0; list && i < list.size(); ++i) {
    const std::string at = p + "tokens[" + std::to_string(i) + "].";
    const YAML::Node t = list[i];
    if (!t.IsMap()) r.fail(at.substr(0, at.size() - 1), "expected a mapping {name, role, sha256}");
    r.only_keys(t, at, {"name", "role", "sha256"});
    AccessToken token;
    token.name = r.text(t, "name", at);
    if (!is_one_word_name(token.name))
      r.fail(at + "name", "'" + token.name +
                              "' is not a name: give 1..64 printable ASCII characters, no spaces");
    const std::string role = r.text(t, "role", at);
    const std::optional<Role> parsed = parse_role(role);
    if (!parsed) r.fail(at + "role", "'" + role + "' is not a role: use observer, operator, admin");
    token.role = *parsed;
    const std::string hex = r.text(t, "sha256", at);
    const std::optional<TokenDigest> digest = digest_from_hex(hex);
    if (!digest)
      r.fail(at + "sha256",
             "expected the token's SHA-256 as 64 hex digits (braccio-gateway --hash-token "
             "prints it), not the token itself");
    token.sha256 = *digest;
    for (const AccessToken& other : c.tokens) {
      if (other.name == token.name)
        r.fail(at + "name", "'" + token.name + "' names two tokens: each needs its own name");
      if (other.sha256 == token.sha256)
        r.fail(at + "sha256", "the same hash as the token '" + other.name +
                                  "': two names for one token would make the identity ambiguous");
    }
    c.tokens.push_back(std::move(token));
  }
  if (!c.token.empty()) c.tokens.push_back(AccessToken{"admin", Role::kAdmin, sha256_of(c.token)});
}

void read_tls(const ConfigReader& r, const YAML::Node& tls, const std::filesystem::path& base_dir,
              TlsConfig& out) {
  const std::string p = "listen.tls.";
  r.only_keys(tls, p, {"cert", "key"});
  for (const char* key : {"cert", "key"}) {
    const std::string file = r.text(tls, key, p);
    if (file.empty()) r.fail(p + key, "must name a PEM file");
    (std::string_view(key) == "cert" ? out.cert : out.key) = resolve(base_dir, file);
  }
}

// A host name would be resolved at every start and could bind a surprise interface.
void check_ip_address(const ConfigReader& r, const std::string& key, const std::string& value) {
  boost::system::error_code ec;
  boost::asio::ip::make_address(value, ec);
  if (ec) {
    r.fail(key, "'" + value +
                    "' is not an IP address: give one such as 127.0.0.1 (loopback), "
                    "0.0.0.0 (every interface) or ::1; host names are not resolved");
  }
}

void read_web(const ConfigReader& r, const YAML::Node& w, const std::filesystem::path& base_dir,
              WebConfig& web) {
  const std::string p = "web.";
  r.only_keys(w, p, {"enabled", "address", "port", "root", "allowed_hosts", "allowed_origins"});
  web.enabled = r.flag_or(w, "enabled", p, web.enabled);
  web.address = r.text_or(w, "address", p, web.address);
  check_ip_address(r, p + "address", web.address);
  web.port = static_cast<std::uint16_t>(r.integer_or(w, "port", p, web.port, 0, 65535));
  // The root may be absent (a gateway without the page still serves the API).
  if (w["root"]) {
    const std::string root = r.text(w, "root", p);
    if (root.empty()) r.fail(p + "root", "must name a directory (or be left out)");
    web.root = resolve(base_dir, root);
  }
  const auto read_list = [&](const char* key, std::vector<std::string>& out,
                             std::string (*normalized)(std::string_view, std::string&)) {
    const YAML::Node list = r.at(w, key, p);
    if (!list || list.IsNull()) return;
    if (!list.IsSequence()) r.fail(p + key, "expected a list of strings");
    for (std::size_t i = 0; i < list.size(); ++i) {
      const std::string at = p + key + "[" + std::to_string(i) + "]";
      if (!list[i].IsScalar()) r.fail(at, "expected a string");
      std::string error;
      const std::string entry = normalized(list[i].Scalar(), error);
      if (entry.empty()) r.fail(at, error);
      out.push_back(entry);
    }
  };
  read_list("allowed_hosts", web.allowed_hosts, &normalized_allowed_host);
  read_list("allowed_origins", web.allowed_origins, &normalized_allowed_origin);
}

void read_journal(const ConfigReader& r, const YAML::Node& j, const std::filesystem::path& base_dir,
                  JournalConfig& journal) {
  const std::string p = "journal.";
  r.only_keys(j, p, {"state_dir", "synchronous", "keep_jobs", "min_free_bytes"});
  const std::string dir = r.text(j, "state_dir", p);
  if (dir.empty())
    r.fail(p + "state_dir", "must name a directory (or leave journal: out: jobs in memory)");
  journal.state_dir = resolve(base_dir, dir);
  journal.synchronous = r.text_or(j, "synchronous", p, journal.synchronous);
  if (journal.synchronous != "full" && journal.synchronous != "normal")
    r.fail(p + "synchronous", "'" + journal.synchronous +
                                  "' is not one: use full (survives a power cut) or normal "
                                  "(survives a crash of the gateway)");
  journal.keep_jobs = static_cast<std::uint64_t>(
      r.integer_or(j, "keep_jobs", p, static_cast<long long>(journal.keep_jobs), 1, 100000000));
  journal.min_free_bytes = static_cast<std::uint64_t>(r.integer_or(
      j, "min_free_bytes", p, static_cast<long long>(journal.min_free_bytes), 0, 1LL << 40));
}

// One --set KEY=VALUE written into the tree, creating the sections on the way.
void apply_set(const ConfigReader& r, YAML::Node root, const std::string& assignment) {
  const std::size_t equals = assignment.find('=');
  const std::string key = assignment.substr(0, equals);
  if (equals == std::string::npos || key.empty() || key.front() == '.' || key.back() == '.' ||
      key.find("..") != std::string::npos)
    r.fail("--set " + assignment,
           "give KEY=VALUE, KEY a dotted path as in the file (backend.twin.pacing=max)");
  YAML::Node value;
  try {
    value = YAML::Load(assignment.substr(equals + 1));
  } catch (const YAML::Exception& e) {
    r.fail("--set " + key, "the value is not YAML: " + e.msg);
  }
  YAML::Node node = root;
  std::size_t begin = 0;
  for (std::size_t dot; (dot = key.find('.', begin)) != std::string::npos; begin = dot + 1) {
    const std::string section = key.substr(0, dot);
    const std::string part = key.substr(begin, dot - begin);
    YAML::Node child = node[part];
    if (!child || child.IsNull()) {
      node[part] = YAML::Node(YAML::NodeType::Map);
    } else if (!child.IsMap()) {
      r.fail("--set " + key, section + " is a value in the file, not a section");
    }
    node.reset(node[part]);  // reset: `node = ...` would overwrite what node refers to
  }
  node[key.substr(begin)] = value;
}

// A calibration's mapping, inline or in its file: {servo_offsets_deg: {M1..M6: degrees}}. The
// URDF's bound (max_servo_offset_deg) is load_arm's to check: the URDF is not read here.
void read_offsets(const ConfigReader& r, const YAML::Node& node, const std::string& path,
                  ArmConfig& arm) {
  if (node && !node.IsMap())
    r.fail(path.substr(0, path.size() - 1), "expected {servo_offsets_deg: {M1..M6: degrees}}");
  r.only_keys(node, path, {"servo_offsets_deg"});
  arm.servo_offsets_deg = r.per_servo_in(node, "servo_offsets_deg", path, -90.0, 90.0, "deg");
}

void read_calibration(const ConfigReader& r, const YAML::Node& arm,
                      const std::filesystem::path& base_dir, ArmConfig& out) {
  const YAML::Node calibration = arm["calibration"];
  if (!calibration.IsScalar()) {
    read_offsets(r, calibration, "arm.calibration.", out);
    return;
  }
  out.calibration_file = resolve(base_dir, r.text(arm, "calibration", "arm."));
  std::ifstream in(out.calibration_file);
  if (!in) {
    r.fail("arm.calibration", "cannot open the calibration file " + out.calibration_file.string() +
                                  ": " + std::strerror(errno));
  }
  std::stringstream text;
  text << in.rdbuf();
  const ConfigReader file_reader{out.calibration_file.string()};
  const YAML::Node root = file_reader.load(text.str());
  if (!root || root.IsNull()) file_reader.fail("(file)", "empty: expected servo_offsets_deg");
  read_offsets(file_reader, root, "", out);
}

}  // namespace

Config parse_config(std::string_view yaml, const std::filesystem::path& base_dir,
                    std::string_view source_name, const LoadOptions& options) {
  const ConfigReader r{std::string(source_name)};
  Config c;
  c.source = std::string(source_name);
  c.arm.urdf = braccio::build_paths::urdf();
  c.web.root = braccio::build_paths::web_root();
  YAML::Node root = r.load(std::string(yaml));
  if (root && !root.IsNull() && !root.IsMap())
    r.fail("(file)", "expected a mapping at the top level");
  if (!options.set.empty() || !options.scene.empty()) {
    if (!root || root.IsNull()) root = YAML::Node(YAML::NodeType::Map);
    for (const std::string& assignment : options.set) apply_set(r, root, assignment);
    if (!options.scene.empty()) {
      YAML::Node backend = root["backend"];
      if (!backend || backend.IsNull()) root["backend"] = YAML::Node(YAML::NodeType::Map);
      if (!root["backend"].IsMap()) r.fail("backend", "expected a section (kind, twin, mega)");
      set_cell_scene(root["backend"], options.scene);
    }
  }
  if (!root || root.IsNull()) {
    c.backend = parse_backend_config(r, YAML::Node(), base_dir);
    return c;
  }
  r.only_keys(root, "",
              {"listen", "auth", "log", "arm", "backend", "limits", "web", "journal", "faults"});
  if (const YAML::Node listen = r.section(root, "listen", "")) {
    r.only_keys(listen, "listen.", {"address", "port", "tls"});
    c.listen_address = r.text_or(listen, "address", "listen.", c.listen_address);
    check_ip_address(r, "listen.address", c.listen_address);
    c.port = static_cast<std::uint16_t>(r.integer_or(listen, "port", "listen.", c.port, 0, 65535));
    if (const YAML::Node tls = r.section(listen, "tls", "listen."))
      read_tls(r, tls, base_dir, c.tls);
  }
  if (const YAML::Node auth = r.section(root, "auth", "")) read_auth(r, auth, c);
  if (const YAML::Node log = r.section(root, "log", "")) {
    r.only_keys(log, "log.", {"level"});
    c.log_level = r.text_or(log, "level", "log.", c.log_level);
    if (!is_log_level(c.log_level))
      r.fail("log.level",
             "'" + c.log_level +
                 "' is not a level: use trace, debug, info, warn, error, critical, off");
  }
  if (const YAML::Node arm = r.section(root, "arm", "")) {
    r.only_keys(arm, "arm.", {"urdf", "calibration"});
    if (arm["urdf"]) c.arm.urdf = resolve(base_dir, r.text(arm, "urdf", "arm."));
    if (arm["calibration"]) read_calibration(r, arm, base_dir, c.arm);
  }
  c.backend = parse_backend_config(r, r.section(root, "backend", ""), base_dir);
  if (const YAML::Node l = r.section(root, "limits", "")) read_limits(r, l, c.limits);
  if (const YAML::Node w = r.section(root, "web", "")) read_web(r, w, base_dir, c.web);
  if (const YAML::Node j = r.section(root, "journal", "")) read_journal(r, j, base_dir, c.journal);
  if (const YAML::Node f = r.section(root, "faults", "")) {
    r.only_keys(f, "faults.", {"injection"});
    c.faults.injection = r.flag_or(f, "injection", "faults.", c.faults.injection);
  }
  if (options.require_credentials && drives_real_arm(c) && c.tokens.empty() && !c.auth_open)
    r.fail("auth.tokens",
           "backend.mega.device drives a real arm and the config gives no token: every local "
           "user, process and web page could move it. Give auth.tokens ({name, role, sha256}; "
           "braccio-gateway --hash-token prints a token's sha256), or say auth.open: true to "
           "run it open on loopback anyway");
  return c;
}

model::ArmModel load_arm(const Config& config) {
  const model::ArmModel urdf = [&] {
    try {
      return model::ArmModel::load(config.arm.urdf);
    } catch (const model::ModelError& e) {
      throw ConfigError(config.source.string() + ": arm.urdf: " + e.what());
    }
  }();
  try {
    return urdf.with_servo_offsets(config.arm.servo_offsets_deg);
  } catch (const model::ModelError& e) {
    const std::string where = config.arm.calibration_file.empty()
                                  ? config.source.string() + ": arm.calibration.servo_offsets_deg"
                                  : config.arm.calibration_file.string() + ": servo_offsets_deg";
    throw ConfigError(where + ": " + e.what());
  }
}

bool drives_real_arm(const Config& config) {
  return config.backend.kind == BackendKind::kMega && !config.backend.mega.device.empty();
}

bool is_log_level(std::string_view level) {
  for (const char* l : {"trace", "debug", "info", "warn", "error", "critical", "off"}) {
    if (level == l) return true;
  }
  return false;
}

Config load_config(const std::filesystem::path& path, const LoadOptions& options) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec))
    throw ConfigError(path.string() + ": is a directory, not a config file");
  std::ifstream in(path);
  if (!in) throw ConfigError(path.string() + ": cannot open the config file");
  std::stringstream ss;
  ss << in.rdbuf();
  if (in.bad()) throw ConfigError(path.string() + ": cannot read the config file");
  const std::string text = ss.str();
  if (text.find_first_not_of(" \t\r\n") == std::string::npos) {
    throw ConfigError(path.string() +
                      ": the config file is empty (assets/config/twin.yaml shows every key)");
  }
  return parse_config(text, path.parent_path(), path.string(), options);
}

std::vector<std::string> shipped_config_names() {
  std::vector<std::string> names;
  std::error_code ec;
  for (const auto& entry :
       std::filesystem::directory_iterator(braccio::build_paths::config_dir(), ec)) {
    if (entry.path().extension() == ".yaml") names.push_back(entry.path().stem().string());
  }
  std::sort(names.begin(), names.end());
  return names;
}

std::filesystem::path find_config(const std::string& name_or_path) {
  const std::filesystem::path given(name_or_path);
  std::error_code ec;
  // A directory of that name (the source tree's twin/) does not hide the shipped config.
  if (std::filesystem::is_regular_file(given, ec) || name_or_path.find('/') != std::string::npos ||
      given.has_extension())
    return given;  // a path: load_config says what is wrong with it
  const std::filesystem::path shipped =
      braccio::build_paths::config_dir() / (name_or_path + ".yaml");
  if (std::filesystem::is_regular_file(shipped, ec)) return shipped;
  std::string names;
  for (const std::string& n : shipped_config_names()) names += (names.empty() ? "" : ", ") + n;
  throw ConfigError(name_or_path + ": no such file, nor a shipped config (" + names + ", in " +
                    braccio::build_paths::config_dir().string() + ")");
}

}  // namespace braccio::gateway
