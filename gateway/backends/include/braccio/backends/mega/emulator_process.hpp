#pragma once
// braccio-mega-sim as a child process: started with the firmware's ELF, its pty path read from
// the "pty /dev/pts/N" line it prints first, stopped with SIGTERM (SIGKILL if it lingers). The
// child runs in its own process group (terminal signals go to the gateway, which stops it) and
// gets SIGTERM if the thread that started it dies, so a killed gateway leaves no emulator behind.
// It always listens on a control socket (control(), HarnessControl in harness/records.hpp) for
// the faults on demand.

#include <sys/types.h>

#include <chrono>
#include <stdexcept>
#include <string>

#include "braccio/backends/mega/mega_config.hpp"

namespace braccio::gateway {

class EmulatorError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class EmulatorProcess {
 public:
  /// Starts the emulator and waits up to `timeout` for its pty line; throws EmulatorError
  /// with what it printed or why it could not start.
  EmulatorProcess(const MegaEmulatorConfig& config, std::chrono::milliseconds timeout);
  ~EmulatorProcess();
  EmulatorProcess(const EmulatorProcess&) = delete;
  EmulatorProcess& operator=(const EmulatorProcess&) = delete;

  const std::string& pty() const { return pty_; }
  /// The side channel's socket (harness_channel.hpp) when it runs with a scene; else empty.
  const std::string& channel() const { return channel_; }
  /// Its control socket (send_harness_control), for the faults on demand.
  const std::string& control() const { return control_; }
  pid_t pid() const { return pid_; }
  /// Whether the child still runs (reaps it if it exited).
  bool running();

 private:
  void stop();

  pid_t pid_ = -1;
  int stdout_fd_ = -1;
  std::string pty_;
  std::string channel_;
  std::string control_;
};

}  // namespace braccio::gateway
