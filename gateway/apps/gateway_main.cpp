// braccio-gateway: the gateway server.
//
//   braccio-gateway --config assets/config/twin.yaml [--port N] [--log-level LEVEL]
//                   [--set KEY=VALUE ...] [--scene FILE]   # the file changed for this run
//   braccio-gateway --config mega-sim ...                  # a shipped config, by name
//   braccio-gateway --config C --describe   # what C runs (backend, real arm, journal, web) as
//                                         # YAML on stdout; starts nothing (for test runners)
//   braccio-gateway --hash-token < token-file   # prints the token's sha256 for auth.tokens
//   braccio-gateway --check-journal [FILE] [--config C]  # reads a journal (FILE, or the
//                                         # config's), starts nothing; 0 readable, 1 not
//
// Once it listens it prints one line to stdout, "listening on ADDRESS:PORT" (with the port the
// OS chose for --port 0), so that a test or a script can start it and read where it is; with
// web.enabled a second line follows, "web listening on ADDRESS:PORT" (HTTP and /api).
// SIGINT, SIGTERM or SIGHUP holds the arm, ends the running job with the reason, tells every client
// and exits with status 0.

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>
#include <sys/resource.h>

#include <yaml-cpp/yaml.h>

#include <CLI/CLI.hpp>
#include <boost/asio.hpp>
#include <csignal>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <iostream>
#include <memory>
#include <string>
#include <utility>  // before Asio: 1.74's awaitable.hpp uses std::exchange without it
#include <vector>

#include "braccio/api/protocol.hpp"
#include "braccio/backends/backend_factory.hpp"
#include "braccio/common/version.hpp"
#include "braccio/jobs/sqlite_job_store.hpp"
#include "braccio/model/arm_model.hpp"
#include "braccio/server/auth.hpp"
#include "braccio/server/config.hpp"
#include "braccio/server/server.hpp"

using namespace braccio;

namespace {

/// Raises the soft limit on open files to the hard limit: every monitoring client is a socket,
/// and the usual soft limit (1024) would refuse connections long before the io thread is busy.
void raise_open_file_limit() {
  rlimit r{};
  if (getrlimit(RLIMIT_NOFILE, &r) != 0) return;
  const rlim_t before = r.rlim_cur;
  if (r.rlim_cur < r.rlim_max) {
    r.rlim_cur = r.rlim_max;
    if (setrlimit(RLIMIT_NOFILE, &r) != 0) {
      spdlog::warn("open files: cannot raise the soft limit from {} to {}", before, r.rlim_max);
      return;
    }
  }
  spdlog::info("open files: soft limit {} (was {}, hard limit {})", r.rlim_cur, before, r.rlim_max);
}

/// --describe's YAML: what a test runner needs to know of a config before it starts it.
std::string describe_config(const std::filesystem::path& path, const gateway::Config& config) {
  const bool mega = config.backend.kind == gateway::BackendKind::kMega;
  const auto& emulator = config.backend.mega.emulator;
  YAML::Emitter out;
  out << YAML::BeginMap;
  out << YAML::Key << "config" << YAML::Value << path.lexically_normal().string();
  out << YAML::Key << "backend" << YAML::Value << (mega ? "mega" : "twin");
  out << YAML::Key << "real_arm" << YAML::Value << gateway::drives_real_arm(config);
  out << YAML::Key << "emulator" << YAML::Value << (mega && emulator.has_value());
  // What the backend measures of the cell: the twin, and an emulator with the twin behind it.
  out << YAML::Key << "physics" << YAML::Value
      << (!mega || (emulator.has_value() && !emulator->scene.empty()));
  out << YAML::Key << "journal" << YAML::Value << !config.journal.state_dir.empty();
  out << YAML::Key << "web" << YAML::Value << config.web.enabled;
  out << YAML::Key << "tls" << YAML::Value << config.tls.enabled();
  out << YAML::Key << "tokens" << YAML::Value << !config.tokens.empty();
  out << YAML::EndMap;
  return out.c_str();
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"braccio-gateway: one protobuf-over-TCP API for the Braccio and its twin"};
  app.set_version_flag("--version", braccio::version::line("braccio-gateway"));
  std::string config_path;
  int port = -1;
  std::string log_level;
  bool hash_token = false;
  std::string check_journal;
  app.add_option("--config", config_path, "the gateway's YAML config (assets/config/twin.yaml)");
  // From stdin, never the command line: a command line is visible to every user in ps.
  app.add_flag("--hash-token", hash_token,
               "read a token from stdin (its first line) and print its sha256 for auth.tokens");
  app.add_option("--port", port, "listen on this port instead of the config's (0 = any free port)")
      ->check(CLI::Range(0, 65535));
  app.add_option("--log-level", log_level, "override the config's log.level");
  std::vector<std::string> set;
  std::string scene;
  bool describe = false;
  app.add_option("--set", set,
                 "KEY=VALUE: as if the config said so (web.enabled=false, "
                 "backend.twin.pacing=max); VALUE in YAML, a relative path as in the file")
      ->allow_extra_args(false);
  app.add_option("--scene", scene,
                 "the cell's scene file: the twin's, or on the Mega the preflight's, the shadow "
                 "twin's and an emulator's physics'");
  app.add_flag("--describe", describe,
               "print what the config runs (YAML: config, backend, real_arm, emulator, physics, "
               "journal, web, tls, tokens) and exit; starts nothing");
  auto* check = app.add_option("--check-journal", check_journal,
                               "read a job journal (this file, or --config's) and say what it "
                               "holds or why it cannot be read; starts nothing")
                    ->expected(0, 1);
  CLI11_PARSE(app, argc, argv);
  if (*check) {
    try {
      if (check_journal.empty()) {
        if (config_path.empty()) {
          std::fprintf(stderr, "--check-journal: give the journal's file, or --config\n");
          return 1;
        }
        const gateway::Config config = gateway::load_config(config_path);
        if (config.journal.state_dir.empty()) {
          std::fprintf(stderr, "--check-journal: %s has no journal (jobs in memory)\n",
                       config_path.c_str());
          return 1;
        }
        check_journal = config.journal.file().string();
      }
      std::printf("%s\n", gateway::SqliteJobStore::check(check_journal).c_str());
      return 0;
    } catch (const std::exception& e) {
      std::fprintf(stderr, "braccio-gateway --check-journal: %s\n", e.what());
      return 1;
    }
  }
  if (hash_token) {
    std::string token;
    std::getline(std::cin, token);
    if (token.empty()) {
      std::fprintf(stderr, "--hash-token: no token on stdin (give it as its first line)\n");
      return 1;
    }
    std::printf("%s\n", gateway::hex_of(gateway::sha256_of(token)).c_str());
    return 0;
  }
  if (config_path.empty()) {
    std::fprintf(stderr,
                 "--config is required (assets/config/twin.yaml, or a shipped config's "
                 "name: twin, mega-sim, ...)\n");
    return 1;
  }
  gateway::LoadOptions load_options;
  load_options.set = set;
  if (!scene.empty()) load_options.scene = std::filesystem::absolute(scene).lexically_normal();
  if (describe) {
    try {
      load_options.require_credentials = false;
      const std::filesystem::path path = gateway::find_config(config_path);
      const gateway::Config config = gateway::load_config(path, load_options);
      std::printf("%s\n", describe_config(std::filesystem::absolute(path), config).c_str());
      return 0;
    } catch (const std::exception& e) {
      std::fprintf(stderr, "braccio-gateway --describe: %s\n", e.what());
      return 1;
    }
  }

  spdlog::set_default_logger(spdlog::stderr_color_mt("gateway"));
  try {
    config_path = gateway::find_config(config_path).string();
    gateway::Config config = gateway::load_config(config_path, load_options);
    if (port >= 0) config.port = static_cast<std::uint16_t>(port);
    if (!log_level.empty()) {
      if (!gateway::is_log_level(log_level)) {
        spdlog::error("--log-level {}: use trace, debug, info, warn, error, critical or off",
                      log_level);
        return 1;
      }
      config.log_level = log_level;
    }
    spdlog::set_level(spdlog::level::from_str(config.log_level));
    raise_open_file_limit();
    if (!config.token.empty())
      spdlog::warn(
          "{}: auth.token is deprecated (a token in plain text): it is one admin token "
          "named 'admin'; write auth.tokens: [{{name: admin, role: admin, sha256: ...}}] "
          "(braccio-gateway --hash-token prints the hash)",
          config_path);

    const model::ArmModel arm = gateway::load_arm(config);
    std::unique_ptr<gateway::Backend> backend;
    try {
      backend = gateway::make_backend(config.backend, arm);
    } catch (const gateway::ConfigError& e) {
      spdlog::error("{}: {}", config_path, e.what());
      return 1;
    }

    boost::asio::io_context io(1);
    gateway::Server server(io, config, arm, *backend);
    // SIGHUP too: a closed terminal must hold the arm and say goodbye, not kill the gateway.
    boost::asio::signal_set signals(io, SIGINT, SIGTERM, SIGHUP);
    signals.async_wait([&](const boost::system::error_code& ec, int signo) {
      if (ec) return;
      server.shutdown(signo == SIGINT   ? "SIGINT received"
                      : signo == SIGHUP ? "SIGHUP received"
                                        : "SIGTERM received");
    });
    server.start();
    spdlog::info("{} on {} ({}), listening on {}:{}", braccio::version::line("braccio-gateway"),
                 backend->description(), config_path, config.listen_address, server.port());
    std::printf("listening on %s:%u\n", config.listen_address.c_str(),
                static_cast<unsigned>(server.port()));
    if (config.web.enabled) {
      std::printf("web listening on %s:%u\n", config.web.address.c_str(),
                  static_cast<unsigned>(server.web_port()));
    }
    std::fflush(stdout);
    io.run();
    backend->stop();
    spdlog::info("stopped");
    return 0;
  } catch (const std::exception& e) {
    spdlog::error("{}", e.what());
    return 1;
  }
}
