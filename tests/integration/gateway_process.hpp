#pragma once
// A real braccio-gateway process for a test: started with a config and --port 0, its port read
// from the "listening on ADDRESS:PORT" line it prints once ready, stopped with SIGTERM. Its
// exit is checked: a gateway that does not exit 0 on SIGTERM fails the test that ran it (in a
// sanitizer build that is where a leak or a race reported at exit shows).

#include <poll.h>
#include <signal.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <cerrno>
#include <chrono>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "time_scale.hpp"

namespace braccio::testing {

class GatewayProcess {
 public:
  /// `extra`: more arguments after the config and the port (`--set KEY=VALUE`, ...).
  GatewayProcess(const std::string& executable, const std::string& config,
                 const std::vector<std::string>& extra = {}) {
    std::vector<std::string> args{executable, "--config", config, "--port", "0"};
    args.insert(args.end(), extra.begin(), extra.end());
    std::vector<char*> argv;
    for (std::string& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    int out[2];
    if (pipe(out) != 0) throw std::runtime_error("pipe failed");
    pid_ = fork();
    if (pid_ < 0) throw std::runtime_error("fork failed");
    if (pid_ == 0) {
      dup2(out[1], STDOUT_FILENO);
      close(out[0]);
      close(out[1]);
      execv(executable.c_str(), argv.data());
      _exit(127);
    }
    close(out[1]);
    stdout_fd_ = out[0];
    // Its first line, within a deadline: a gateway that hangs before it listens fails the test
    // here with what it printed, rather than leaving it to CTest's timeout.
    std::string s;
    const auto deadline = std::chrono::steady_clock::now() + scaled(kStartTimeout);
    while (s.empty() || s.back() != '\n') {
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
          deadline - std::chrono::steady_clock::now());
      pollfd p{stdout_fd_, POLLIN, 0};
      const int ready = left.count() > 0 ? ::poll(&p, 1, static_cast<int>(left.count()) + 1) : 0;
      if (ready < 0 && errno == EINTR) continue;
      if (ready <= 0) {
        kill_now();
        throw std::runtime_error("braccio-gateway printed no \"listening on\" line within " +
                                 std::to_string(scaled(kStartTimeout).count()) + " ms (" +
                                 executable + " --config " + config + "); it printed: " + s);
      }
      char c = 0;
      const ssize_t n = ::read(stdout_fd_, &c, 1);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) {
        kill_now();
        throw std::runtime_error("braccio-gateway exited before it listened (" + executable +
                                 " --config " + config + ")");
      }
      s.push_back(c);
    }
    const auto colon = s.rfind(':');
    if (s.rfind("listening on ", 0) != 0 || colon == std::string::npos) {
      kill_now();
      throw std::runtime_error("unexpected first line from braccio-gateway: " + s);
    }
    port_ = static_cast<std::uint16_t>(std::stoi(s.substr(colon + 1)));
  }
  ~GatewayProcess() {
    if (pid_ > 0 && !exited_) {
      const int status = stop(SIGTERM, kStopTimeout);
      if (status != 0)
        ADD_FAILURE() << "braccio-gateway (pid " << pid_ << ") "
                      << (status < 0 ? "did not exit normally within " +
                                           std::to_string(scaled(kStopTimeout).count()) + " ms"
                                     : "exited with status " + std::to_string(status))
                      << " on SIGTERM at the end of the test";
    }
    kill_now();
    if (stdout_fd_ >= 0) ::close(stdout_fd_);
  }
  GatewayProcess(const GatewayProcess&) = delete;
  GatewayProcess& operator=(const GatewayProcess&) = delete;

  std::uint16_t port() const { return port_; }
  pid_t pid() const { return pid_; }

  /// Sends `signo` and waits (up to `timeout`) for the exit; returns the exit status, or -1 if
  /// it did not exit normally in time.
  int stop(int signo, std::chrono::milliseconds timeout = std::chrono::milliseconds(5000)) {
    kill(pid_, signo);
    const auto deadline = std::chrono::steady_clock::now() + scaled(timeout);
    while (std::chrono::steady_clock::now() < deadline) {
      int status = 0;
      if (waitpid(pid_, &status, WNOHANG) == pid_) {
        exited_ = true;
        return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return -1;
  }
  bool alive() const { return !exited_ && kill(pid_, 0) == 0; }

  static constexpr std::chrono::milliseconds kStartTimeout{20000};
  static constexpr std::chrono::milliseconds kStopTimeout{10000};

 private:
  void kill_now() {
    if (pid_ > 0 && !exited_) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
      exited_ = true;
    }
  }

  pid_t pid_ = -1;
  int stdout_fd_ = -1;
  std::uint16_t port_ = 0;
  bool exited_ = false;
};

}  // namespace braccio::testing
