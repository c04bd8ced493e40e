#pragma once
// A real braccio-gateway process for a test: started with a config and --port 0, its port read
// from the "listening on ADDRESS:PORT" line it prints once ready, stopped with SIGTERM.

#include <signal.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <stdexcept>
#include <string>
#include <thread>

namespace braccio::testing {

class GatewayProcess {
 public:
  GatewayProcess(const std::string& executable, const std::string& config) {
    int out[2];
    if (pipe(out) != 0) throw std::runtime_error("pipe failed");
    pid_ = fork();
    if (pid_ < 0) throw std::runtime_error("fork failed");
    if (pid_ == 0) {
      dup2(out[1], STDOUT_FILENO);
      close(out[0]);
      close(out[1]);
      execl(executable.c_str(), executable.c_str(), "--config", config.c_str(), "--port", "0",
            static_cast<char*>(nullptr));
      _exit(127);
    }
    close(out[1]);
    stdout_ = fdopen(out[0], "r");
    char line[256];
    if (!std::fgets(line, sizeof line, stdout_)) {
      throw std::runtime_error("braccio-gateway exited before it listened (" + executable + ")");
    }
    const std::string s(line);
    const auto colon = s.rfind(':');
    if (s.rfind("listening on ", 0) != 0 || colon == std::string::npos) {
      throw std::runtime_error("unexpected first line from braccio-gateway: " + s);
    }
    port_ = static_cast<std::uint16_t>(std::stoi(s.substr(colon + 1)));
  }
  ~GatewayProcess() {
    if (pid_ > 0 && !exited_) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
    if (stdout_) std::fclose(stdout_);
  }
  GatewayProcess(const GatewayProcess&) = delete;
  GatewayProcess& operator=(const GatewayProcess&) = delete;

  std::uint16_t port() const { return port_; }
  pid_t pid() const { return pid_; }

  /// Sends `signo` and waits (up to `timeout`) for the exit; returns the exit status, or -1 if
  /// it did not exit normally in time.
  int stop(int signo, std::chrono::milliseconds timeout = std::chrono::milliseconds(5000)) {
    kill(pid_, signo);
    const auto deadline = std::chrono::steady_clock::now() + timeout;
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

 private:
  pid_t pid_ = -1;
  std::FILE* stdout_ = nullptr;
  std::uint16_t port_ = 0;
  bool exited_ = false;
};

}  // namespace braccio::testing
