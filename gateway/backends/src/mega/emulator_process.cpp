#include "braccio/backends/mega/emulator_process.hpp"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <thread>
#include <vector>

namespace braccio::gateway {

EmulatorProcess::EmulatorProcess(const MegaEmulatorConfig& config,
                                 std::chrono::milliseconds timeout) {
  const std::string program = config.program.string();
  if (access(program.c_str(), X_OK) != 0) {
    throw EmulatorError("backend.mega.emulator.program: " + program +
                        " is not an executable (build braccio-mega-sim, or give its path)");
  }
  std::vector<std::string> args = {program, "--pacing", "realtime"};
  if (!config.elf.empty()) args.insert(args.end(), {"--elf", config.elf.string()});
  if (config.corrupt_rate > 0.0)
    args.insert(args.end(), {"--corrupt", std::to_string(config.corrupt_rate)});
  if (config.drop_rate > 0.0) args.insert(args.end(), {"--drop", std::to_string(config.drop_rate)});
  if (!config.record.empty()) args.insert(args.end(), {"--record", config.record.string()});
  // The harness listens on its sockets before it prints its pty line.
  static std::atomic<int> started{0};
  const std::string stem =
      "/tmp/braccio-harness-" + std::to_string(getpid()) + "-" + std::to_string(++started);
  control_ = stem + "-control.sock";
  args.insert(args.end(), {"--control", control_});
  if (!config.scene.empty()) {
    // Its boot runs fast up to full servo power, so the gateway never streams into the 6 s soft
    // start.
    channel_ = stem + ".sock";
    args.insert(args.end(),
                {"--scene", config.scene.string(), "--channel", channel_, "--fast-boot"});
  }
  int out[2];
  if (pipe2(out, O_CLOEXEC) != 0) throw EmulatorError(std::string("pipe: ") + strerror(errno));
  const pid_t parent = getpid();
  pid_ = fork();
  if (pid_ < 0) {
    close(out[0]);
    close(out[1]);
    throw EmulatorError(std::string("fork: ") + strerror(errno));
  }
  if (pid_ == 0) {
    // Its own process group: a Ctrl-C at the terminal reaches the gateway, which holds the arm
    // and then stops the emulator, not the emulator first (a lost link on every exit).
    setpgid(0, 0);
    prctl(PR_SET_PDEATHSIG, SIGTERM);
    if (getppid() != parent) _exit(1);  // the gateway died before the prctl took effect
    dup2(out[1], STDOUT_FILENO);
    // Nothing of the gateway's (its clients' sockets, the serial port) may live on in the
    // emulator: a session the gateway closes must close for its client.
    if (close_range(3, ~0u, 0) != 0) {
      for (int fd = 3; fd < 1024; ++fd) close(fd);
    }
    std::vector<char*> argv;
    for (std::string& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    execv(argv[0], argv.data());
    _exit(127);
  }
  close(out[1]);
  stdout_fd_ = out[0];

  std::string line;
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (line.empty() || line.back() != '\n') {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
        deadline - std::chrono::steady_clock::now());
    pollfd p{stdout_fd_, POLLIN, 0};
    const int ready = left.count() > 0 ? ::poll(&p, 1, static_cast<int>(left.count()) + 1) : 0;
    if (ready < 0 && errno == EINTR) continue;
    char c = 0;
    const ssize_t n = ready > 0 ? ::read(stdout_fd_, &c, 1) : 0;
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      stop();
      throw EmulatorError(
          program +
          (ready <= 0 ? " printed no pty line within " + std::to_string(timeout.count()) + " ms"
                      : " exited before it printed its pty") +
          (line.empty() ? std::string() : " (it printed: " + line + ")"));
    }
    line.push_back(c);
  }
  line.pop_back();
  if (line.rfind("pty ", 0) != 0) {
    stop();
    throw EmulatorError(program + ": expected \"pty PATH\" first, got \"" + line + "\"");
  }
  pty_ = line.substr(4);
}

EmulatorProcess::~EmulatorProcess() { stop(); }

bool EmulatorProcess::running() {
  if (pid_ <= 0) return false;
  int status = 0;
  if (waitpid(pid_, &status, WNOHANG) == pid_) {
    pid_ = -1;
    return false;
  }
  return true;
}

void EmulatorProcess::stop() {
  if (pid_ > 0) {
    kill(pid_, SIGTERM);
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(2);
    int status = 0;
    while (waitpid(pid_, &status, WNOHANG) != pid_) {
      if (std::chrono::steady_clock::now() > deadline) {
        kill(pid_, SIGKILL);
        waitpid(pid_, &status, 0);
        break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    pid_ = -1;
  }
  if (stdout_fd_ >= 0) {
    close(stdout_fd_);
    stdout_fd_ = -1;
  }
}

}  // namespace braccio::gateway
