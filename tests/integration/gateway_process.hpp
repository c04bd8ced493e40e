#pragma once
// A real braccio-gateway process for a test: started with a config and --port 0, its port read
// from the "listening on ADDRESS:PORT" line it prints once ready, stopped with SIGTERM. Its
// exit is checked: a gateway that does not exit 0 on SIGTERM fails the test that ran it (in a
// sanitizer build that is where a leak or a race reported at exit shows).

#include <signal.h>
#include <sys/types.h>

#include <gtest/gtest.h>

#include <chrono>
#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "support/child_process.hpp"
#include "time_scale.hpp"

namespace braccio::testing {

class GatewayProcess {
 public:
  /// `extra`: more arguments after the config and the port (`--set KEY=VALUE`, ...).
  GatewayProcess(const std::string& executable, const std::string& config,
                 const std::vector<std::string>& extra = {})
      : process_(arguments(executable, config, extra)) {
    // Its first line, within a deadline: a gateway that hangs before it listens fails the test
    // here with what it printed, rather than leaving it to CTest's timeout.
    const std::optional<std::string> line = process_.read_line(scaled(kStartTimeout));
    if (!line && process_.stdout_closed()) {
      process_.kill_now();
      throw std::runtime_error("braccio-gateway exited before it listened (" + executable +
                               " --config " + config + ")");
    }
    if (!line) {
      process_.kill_now();
      throw std::runtime_error("braccio-gateway printed no \"listening on\" line within " +
                               std::to_string(scaled(kStartTimeout).count()) + " ms (" +
                               executable + " --config " + config +
                               "); it printed: " + process_.unfinished_line());
    }
    const auto colon = line->rfind(':');
    if (line->rfind("listening on ", 0) != 0 || colon == std::string::npos) {
      process_.kill_now();
      throw std::runtime_error("unexpected first line from braccio-gateway: " + *line);
    }
    port_ = static_cast<std::uint16_t>(std::stoi(line->substr(colon + 1)));
  }
  ~GatewayProcess() {
    if (process_.exited()) return;
    const int status = stop(SIGTERM, kStopTimeout);
    if (status != 0)
      ADD_FAILURE() << "braccio-gateway (pid " << pid() << ") "
                    << (status < 0 ? "did not exit normally within " +
                                         std::to_string(scaled(kStopTimeout).count()) + " ms"
                                   : "exited with status " + std::to_string(status))
                    << " on SIGTERM at the end of the test";
  }
  GatewayProcess(const GatewayProcess&) = delete;
  GatewayProcess& operator=(const GatewayProcess&) = delete;

  std::uint16_t port() const { return port_; }
  /// The web port, from the "web listening on ADDRESS:PORT" line a config with web.enabled
  /// prints next (read once, within the start deadline).
  std::uint16_t web_port() {
    if (web_port_ == 0) {
      const std::optional<std::string> line = process_.read_line(scaled(kStartTimeout));
      const auto colon = line ? line->rfind(':') : std::string::npos;
      if (!line || line->rfind("web listening on ", 0) != 0 || colon == std::string::npos)
        throw std::runtime_error("no \"web listening on\" line from braccio-gateway: " +
                                 line.value_or("(none)"));
      web_port_ = static_cast<std::uint16_t>(std::stoi(line->substr(colon + 1)));
    }
    return web_port_;
  }
  pid_t pid() const { return process_.pid(); }

  /// Sends `signo` and waits (up to `timeout`, scaled) for the exit; returns the exit status,
  /// or -1 if it did not exit normally in time.
  int stop(int signo, std::chrono::milliseconds timeout = std::chrono::milliseconds(5000)) {
    return process_.stop(signo, scaled(timeout));
  }
  bool alive() const { return process_.alive(); }

  static constexpr std::chrono::milliseconds kStartTimeout{20000};
  static constexpr std::chrono::milliseconds kStopTimeout{10000};

 private:
  static std::vector<std::string> arguments(const std::string& executable,
                                            const std::string& config,
                                            const std::vector<std::string>& extra) {
    std::vector<std::string> args{executable, "--config", config, "--port", "0"};
    args.insert(args.end(), extra.begin(), extra.end());
    return args;
  }

  ChildProcess process_;
  std::uint16_t port_ = 0;
  std::uint16_t web_port_ = 0;
};

}  // namespace braccio::testing
