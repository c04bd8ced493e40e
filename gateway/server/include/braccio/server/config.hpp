#pragma once
// The gateway's configuration, read from YAML (assets/config/twin.yaml and the like).
// Changing the backend is an edit of `backend:` and nothing else. Paths in the file are
// relative to the file's directory. Loading throws ConfigError naming the file, the key and
// what is allowed; keys not given take the defaults below.
//
//   listen: {address, port, tls: {cert, key}}   auth: {tokens: [{name, role, sha256}], open}
//   log: {level}
//   arm: {urdf, calibration}  the arm, shared by every backend and the planner
//   backend: {kind, twin: {...}}   parsed by the backends (backend_config.hpp)
//   limits: {...}             below
//   web: {enabled, address, port, root, allowed_hosts, allowed_origins}   HTTP and the
//                             WebSocket API (off by default; web_access.hpp: who may use it)
//   journal: {state_dir, synchronous, keep_jobs, min_free_bytes}   the job journal (absent:
//            jobs in memory)
//   faults: {injection}      InjectFault, for testing clients (off by default)

#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "braccio/backends/backend_config.hpp"
#include "braccio/model/arm_model.hpp"
#include "braccio/server/auth.hpp"

namespace braccio::gateway {

struct ArmConfig {
  std::filesystem::path urdf;  // default: the build's braccio::build_paths::urdf()
  // arm.calibration: this arm's servo offsets over the URDF's zero_deg (degrees, M1..M6; see
  // ArmModel::with_servo_offsets), inline as {servo_offsets_deg: {M2: 1.5}}, or a file that
  // holds that mapping (what braccio calibrate writes), named relative to the config.
  std::array<double, 6> servo_offsets_deg{};
  std::filesystem::path calibration_file;  // empty: inline, or none (all 0)
};

struct LimitsConfig {
  std::uint32_t max_queue_depth = 16;         // queued jobs, the running one not counted
  std::uint32_t max_frame_bytes = 1 << 20;    // a request's wire frame body
  std::uint32_t max_pending_events = 1024;    // per client, responses and job events
  std::uint64_t max_pending_bytes = 8 << 20;  // the same in bytes (>= 2 x max_frame_bytes)
  std::uint32_t max_connections = 4096;       // past it a new client is told OVERLOADED
  double hello_timeout_s = 10.0;              // to send Hello after connecting
  double frame_timeout_s = 10.0;              // to finish a wire frame once begun
  double unread_timeout_s = 60.0;  // a client reading nothing while output waits is closed
  // Every client's unread output and half-read input together (memory_budget.hpp): past it
  // the clients holding the most are shed. 256 MiB fits a small machine's gateway.
  std::uint64_t max_total_pending_bytes = 256ull << 20;
  double slow_client_grace_s = 1.0;  // to flush a Goodbye before the socket is closed
  double accel_deg_s2 = 0.0;  // the planner's acceleration limit; 0 = each servo's own (URDF)
  double default_speed_fraction = 0.6;  // of the rated speed, when a job gives 0; 0.01..1
  double max_job_duration_s = 600.0;    // no job's motion is planned longer (1..3600 s)
  double max_planning_s = 5.0;          // no job takes longer to plan (0.1..60 s)
  double place_tolerance_mm = 5.0;      // a pick/place's object ending farther off warns (0.1..100)
  std::uint32_t max_trajectory_waypoints = 2000;
  std::uint32_t max_trajectory_samples = 20000;
  std::uint32_t job_history = 1000;  // finished jobs kept for GetJob / ListJobs (<= 100000)
  std::uint64_t job_history_bytes = 64 << 20;  // and their records' bytes (1 MiB..4 GiB)
};

struct WebConfig {
  bool enabled = false;
  std::string address = "127.0.0.1";  // loopback: the dashboard is not on the network unasked
  std::uint16_t port = 7448;          // 0 = any free port
  std::filesystem::path root;  // static files; default the build's braccio::build_paths::web_root()
  // Beyond the loopback names and IP literals at the web port (web_access.hpp), lower case.
  std::vector<std::string> allowed_hosts;    // Host names: "name" (any port) or "name:port"
  std::vector<std::string> allowed_origins;  // pages elsewhere: "https://name[:port]"
};

struct JournalConfig {
  std::filesystem::path state_dir;  // empty: no journal, the jobs in memory (lost at exit)
  // "full": each commit fsynced, survives a power cut; "normal": survives a crash (kill -9)
  // but may lose the last commits with the power.
  std::string synchronous = "full";
  std::uint64_t keep_jobs = 100000;  // finished jobs kept in the journal (1..100000000)
  // Below this many free bytes on state_dir's filesystem new jobs are refused, so that the jobs
  // accepted can still record their ends (0: no check). The default holds a job's whole life
  // many times over: a WAL at its bound (1 MiB) checkpointed into the file (1 MiB more) and a
  // largest trajectory spec (max_frame_bytes, 1 MiB) written twice (WAL and file), with room
  // left: 8 MiB.
  std::uint64_t min_free_bytes = 8u << 20;

  /// The journal's file under state_dir.
  std::filesystem::path file() const { return state_dir / "journal.sqlite3"; }
};

// TLS on the API's TCP port (the web port stays plain: put a TLS proxy before it if needed).
struct TlsConfig {
  std::filesystem::path cert;  // PEM: the server's certificate, then any intermediates
  std::filesystem::path key;   // PEM: its private key
  bool enabled() const { return !cert.empty(); }
};

// Faults on demand (InjectFault) for users testing their own clients: never on an arm that
// matters. Only tests' own configs turn it on.
struct FaultsConfig {
  bool injection = false;
};

struct Config {
  std::filesystem::path source;  // the file, for messages
  std::string listen_address = "127.0.0.1";
  std::uint16_t port = 7447;
  TlsConfig tls;      // listen.tls; off unless given
  std::string token;  // auth.token, deprecated: one admin token named "admin"
  // auth.tokens, and auth.token's as the last; none: the gateway is open (loopback only).
  std::vector<AccessToken> tokens;
  // auth.open: a gateway on a real arm (a serial device) with no tokens starts only with this
  // said, since every local process and page could then move the arm. Simulators need not.
  bool auth_open = false;
  std::string log_level = "info";  // trace, debug, info, warn, error, critical, off
  ArmConfig arm;
  BackendConfig backend;
  LimitsConfig limits;
  WebConfig web;
  JournalConfig journal;
  FaultsConfig faults;
};

/// What the command line changes in a config before it is checked (braccio-gateway --set,
/// --scene), each as if written in the file, so that an error names the key as it would there.
struct LoadOptions {
  // "key.path=VALUE", VALUE in YAML ("false", "max", "{}"); a relative path in VALUE is, as in
  // the file, relative to the file's directory.
  std::vector<std::string> set;
  // The cell's scene wherever this config's backend has one (set_cell_scene); absolute.
  std::filesystem::path scene;
  // false: a real arm without tokens is not refused (--describe, which starts nothing).
  bool require_credentials = true;
};

/// Refuses a missing, unreadable or empty file and a directory.
Config load_config(const std::filesystem::path& path, const LoadOptions& options = {});
/// An empty string gives the defaults.
Config parse_config(std::string_view yaml, const std::filesystem::path& base_dir,
                    std::string_view source_name = "<string>", const LoadOptions& options = {});

/// `name_or_path` if it is a file or looks like a path; else, a plain name, the shipped config of
/// that name (twin, mega-sim, ...: assets/config/NAME.yaml). Throws ConfigError listing the shipped
/// ones.
std::filesystem::path find_config(const std::string& name_or_path);
/// The shipped configs' names, sorted.
std::vector<std::string> shipped_config_names();

/// The arm the config names (arm.urdf) with its calibration (arm.calibration), which the
/// planner, the preflight, the shadow twin and the firmware all use. Throws ConfigError naming
/// the key for an offset past the URDF's bound, model::ModelError for the URDF itself.
model::ArmModel load_arm(const Config& config);

/// Whether the backend drives hardware (a serial device), so that a wrong move hurts.
bool drives_real_arm(const Config& config);

/// trace, debug, info, warn, error, critical or off.
bool is_log_level(std::string_view level);

}  // namespace braccio::gateway
