#pragma once
// braccio::testing: GoogleTest helpers for your own tests of a program that drives the arm. Test
// it against the twin, then run the same tests against the firmware in the emulator (or the real
// arm): the config picks the backend, the tests stay the same. Header-only; needs GoogleTest,
// the braccio client library and a built braccio-gateway. POSIX (fork/exec), Linux.
//
//   class MyProgram : public braccio::testing::GatewayTest {};
//   TEST_P(MyProgram, PutsTheBallDown) {
//     BRACCIO_NEEDS(object_poses);  // skipped where the backend cannot see the ball
//     auto reply = client().submit(spec);
//     ...
//   }
//   BRACCIO_INSTANTIATE_BACKENDS(MyProgram);  // one run per backend of $BRACCIO_BACKENDS
//
// Gateway: a braccio-gateway process started for the occasion on a free port (--port 0), its
// web port off, its journal (if its config has one) in a fresh directory, its stderr in a log
// file, and on the twin running as fast as the CPU allows; stopped with SIGTERM. The environment:
//   BRACCIO_GATEWAY          the executable (else braccio-gateway on PATH)
//   BRACCIO_BACKENDS         configs to run each GatewayTest on, comma separated: shipped names
//                            (twin, twin-max, mega-sim, mega-physics, mega) or paths; else
//                            BRACCIO_CONFIG, else twin
//   BRACCIO_CONFIG           the config of a Gateway given none (else twin)
//   BRACCIO_PACING           the twin's pacing while a job runs: max (default), realtime or a
//                            factor (2.0); the Mega runs on the wall clock and takes none
//   BRACCIO_ALLOW_HARDWARE=1 lets a config that drives a real arm (--describe: real_arm: true)
//                            start; without it such a Gateway throws before anything moves
//   BRACCIO_TOKEN, BRACCIO_TOKEN_FILE  the token for a config with auth.tokens
// A config with listen.tls is refused (not supported by this helper yet).
//
// The gateway process gets SIGTERM if the thread that started it ends (PR_SET_PDEATHSIG,
// so that a test runner killed by a timeout leaves no gateway behind): start and keep each
// Gateway on a thread that outlives it (a test's own thread does).

#include <fcntl.h>
#include <gtest/gtest.h>
#include <poll.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/stat.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cctype>
#include <cerrno>
#include <chrono>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <system_error>
#include <thread>
#include <utility>
#include <vector>

#include "braccio/client/client.hpp"

namespace braccio::testing {

namespace detail {

inline std::string env(const char* name) {
  const char* v = std::getenv(name);
  return v ? std::string(v) : std::string();
}

inline std::string trim(std::string_view s) {
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.front()))) s.remove_prefix(1);
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.back()))) s.remove_suffix(1);
  return std::string(s);
}

/// The last `lines` lines of the file at `path` (empty if it cannot be read).
inline std::string tail(const std::filesystem::path& path, std::size_t lines = 20) {
  std::ifstream in(path);
  std::deque<std::string> kept;
  for (std::string line; std::getline(in, line);) {
    kept.push_back(std::move(line));
    if (kept.size() > lines) kept.pop_front();
  }
  std::string out;
  for (const auto& l : kept) out += "  " + l + "\n";
  return out;
}

/// "exited with status 1", "killed by signal 9 (Killed)", from a waitpid() status.
inline std::string describe_status(int status) {
  if (WIFEXITED(status)) return "exited with status " + std::to_string(WEXITSTATUS(status));
  if (WIFSIGNALED(status))
    return "killed by signal " + std::to_string(WTERMSIG(status)) + " (" +
           strsignal(WTERMSIG(status)) + ")";
  return "ended with wait status " + std::to_string(status);
}

/// The exit code of a waitpid() status; 128 + N for a process killed by signal N, as a shell says.
inline int exit_code(int status) {
  if (WIFEXITED(status)) return WEXITSTATUS(status);
  if (WIFSIGNALED(status)) return 128 + WTERMSIG(status);
  return -1;
}

struct Fd {
  int fd = -1;
  Fd() = default;
  explicit Fd(int f) : fd(f) {}
  Fd(Fd&& o) noexcept : fd(std::exchange(o.fd, -1)) {}
  Fd& operator=(Fd&& o) noexcept {
    if (this != &o) {
      reset();
      fd = std::exchange(o.fd, -1);
    }
    return *this;
  }
  Fd(const Fd&) = delete;
  Fd& operator=(const Fd&) = delete;
  ~Fd() { reset(); }
  void reset() {
    if (fd >= 0) ::close(fd);
    fd = -1;
  }
};

inline std::pair<Fd, Fd> make_pipe() {
  int p[2];
  if (::pipe2(p, O_CLOEXEC) != 0)
    throw std::runtime_error(std::string("braccio::testing: pipe: ") + std::strerror(errno));
  return {Fd(p[0]), Fd(p[1])};
}

/// Starts `argv` with stdin from /dev/null and stdout and stderr on the descriptors given, and
/// returns its pid; throws if it could not be executed (the reason from the child, not a guess).
inline pid_t spawn(const std::vector<std::string>& argv, int stdout_fd, int stderr_fd) {
  Fd devnull(::open("/dev/null", O_RDONLY | O_CLOEXEC));
  auto [err_r, err_w] = make_pipe();  // the child's exec errno, if exec fails
  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  const pid_t parent = ::getpid();
  const pid_t pid = ::fork();
  if (pid < 0) throw std::runtime_error(std::string("braccio::testing: fork: ") + strerror(errno));
  if (pid == 0) {
    // Only async-signal-safe calls from here on.
    ::prctl(PR_SET_PDEATHSIG, SIGTERM);
    if (::getppid() != parent) ::_exit(127);
    if (devnull.fd >= 0) ::dup2(devnull.fd, STDIN_FILENO);
    ::dup2(stdout_fd, STDOUT_FILENO);
    ::dup2(stderr_fd, STDERR_FILENO);
    ::execv(args[0], args.data());
    const int e = errno;
    [[maybe_unused]] const ssize_t n = ::write(err_w.fd, &e, sizeof e);
    ::_exit(127);
  }
  err_w.reset();
  int e = 0;
  ssize_t n = 0;
  do {
    n = ::read(err_r.fd, &e, sizeof e);
  } while (n < 0 && errno == EINTR);
  if (n == static_cast<ssize_t>(sizeof e)) {
    ::waitpid(pid, nullptr, 0);
    throw std::runtime_error("braccio::testing: cannot run " + argv[0] + ": " + std::strerror(e));
  }
  return pid;
}

/// Waits for `pid` up to `timeout`; its waitpid() status, or empty if it is still running.
inline std::optional<int> wait_for(pid_t pid, std::chrono::milliseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (true) {
    int status = 0;
    const pid_t r = ::waitpid(pid, &status, WNOHANG);
    if (r == pid) return status;
    if (r < 0 && errno != EINTR) return 0;  // not our child any more: nothing to wait for
    if (std::chrono::steady_clock::now() >= deadline) return std::nullopt;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
}

struct Captured {
  int status = 0;
  std::string out;
  std::string err;
};

/// Runs `argv` to its end (killed past `timeout`) and returns what it printed.
inline Captured capture(const std::vector<std::string>& argv, std::chrono::milliseconds timeout) {
  auto [out_r, out_w] = make_pipe();
  auto [err_r, err_w] = make_pipe();
  const pid_t pid = spawn(argv, out_w.fd, err_w.fd);
  out_w.reset();
  err_w.reset();
  Captured c;
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  bool out_open = true, err_open = true;
  while (out_open || err_open) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
        deadline - std::chrono::steady_clock::now());
    pollfd p[2] = {{out_open ? out_r.fd : -1, POLLIN, 0}, {err_open ? err_r.fd : -1, POLLIN, 0}};
    const int ready = left.count() > 0 ? ::poll(p, 2, static_cast<int>(left.count()) + 1) : 0;
    if (ready < 0 && errno == EINTR) continue;
    if (ready <= 0) {
      ::kill(pid, SIGKILL);
      ::waitpid(pid, nullptr, 0);
      throw std::runtime_error("braccio::testing: " + argv[0] + " did not finish within " +
                               std::to_string(timeout.count()) + " ms (" + argv.back() + ")");
    }
    for (int i = 0; i < 2; ++i) {
      if (p[i].fd < 0 || p[i].revents == 0) continue;
      char buf[4096];
      const ssize_t n = ::read(p[i].fd, buf, sizeof buf);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) {
        (i == 0 ? out_open : err_open) = false;
        continue;
      }
      (i == 0 ? c.out : c.err).append(buf, static_cast<std::size_t>(n));
    }
  }
  ::waitpid(pid, &c.status, 0);
  return c;
}

inline std::string join(const std::vector<std::string>& argv) {
  std::string s;
  for (const auto& a : argv) s += (s.empty() ? "" : " ") + a;
  return s;
}

}  // namespace detail

/// The braccio-gateway to run: `given` if not empty, else $BRACCIO_GATEWAY, else braccio-gateway
/// on PATH. Throws if none is an executable file.
inline std::string find_gateway(const std::string& given = {}) {
  const std::string from_env = detail::env("BRACCIO_GATEWAY");
  const std::string path = !given.empty() ? given : from_env;
  if (!path.empty()) {
    if (::access(path.c_str(), X_OK) != 0 || std::filesystem::is_directory(path))
      throw std::runtime_error("braccio-gateway: " + path + " is not an executable file (from " +
                               (given.empty() ? "$BRACCIO_GATEWAY" : "the Gateway's options") +
                               ")");
    return path;
  }
  const std::string dirs = detail::env("PATH");
  for (std::size_t start = 0; start <= dirs.size();) {
    const std::size_t end = std::min(dirs.find(':', start), dirs.size());
    const std::string dir = dirs.substr(start, end - start);
    const std::string candidate = (dir.empty() ? std::string(".") : dir) + "/braccio-gateway";
    if (::access(candidate.c_str(), X_OK) == 0 && !std::filesystem::is_directory(candidate))
      return candidate;
    start = end + 1;
  }
  throw std::runtime_error(
      "braccio-gateway not found: set BRACCIO_GATEWAY to its path or put it on PATH (a build "
      "makes it as build/default/gateway/braccio-gateway)");
}

/// What a config runs, from `braccio-gateway --config C --describe`.
struct Description {
  std::string config;   // the config file's absolute path
  std::string backend;  // "twin" or "mega"
  bool real_arm = false;
  bool emulator = false;
  bool physics = false;
  bool journal = false;
  bool web = false;
  bool tls = false;
  bool tokens = false;
};

/// Runs `executable --config config [extra...] --describe`; throws with the gateway's own words
/// if the config is bad.
inline Description describe(const std::string& executable, const std::string& config,
                            const std::vector<std::string>& extra = {}) {
  std::vector<std::string> argv{executable, "--config", config};
  argv.insert(argv.end(), extra.begin(), extra.end());
  argv.emplace_back("--describe");
  const detail::Captured c = detail::capture(argv, std::chrono::seconds(30));
  if (!WIFEXITED(c.status) || WEXITSTATUS(c.status) != 0)
    throw std::runtime_error("braccio::testing: " + detail::join(argv) + " " +
                             detail::describe_status(c.status) + ": " + detail::trim(c.err));
  std::map<std::string, std::string> kv;
  std::size_t start = 0;
  while (start < c.out.size()) {
    const std::size_t end = std::min(c.out.find('\n', start), c.out.size());
    const std::string line = c.out.substr(start, end - start);
    start = end + 1;
    const std::size_t colon = line.find(':');
    if (colon == std::string::npos) continue;
    std::string value = detail::trim(std::string_view(line).substr(colon + 1));
    if (value.size() >= 2 && (value.front() == '"' || value.front() == '\'') &&
        value.back() == value.front()) {
      const char quote = value.front();
      std::string unquoted;
      for (std::size_t i = 1; i + 1 < value.size(); ++i) {
        if (quote == '"' && value[i] == '\\' && i + 2 < value.size())
          ++i;
        else if (quote == '\'' && value[i] == '\'' && i + 2 < value.size())
          ++i;  // '' is '
        unquoted.push_back(value[i]);
      }
      value = unquoted;
    }
    kv[detail::trim(std::string_view(line).substr(0, colon))] = value;
  }
  auto get = [&](const std::string& key) {
    const auto it = kv.find(key);
    if (it == kv.end())
      throw std::runtime_error("braccio::testing: " + detail::join(argv) + " said no \"" + key +
                               "\" (is the gateway older than this header?); it printed:\n" +
                               c.out);
    return it->second;
  };
  auto flag = [&](const std::string& key) {
    const std::string v = get(key);
    if (v != "true" && v != "false")
      throw std::runtime_error("braccio::testing: " + detail::join(argv) + ": " + key + " is \"" +
                               v + "\", expected true or false");
    return v == "true";
  };
  Description d;
  d.config = get("config");
  d.backend = get("backend");
  d.real_arm = flag("real_arm");
  d.emulator = flag("emulator");
  d.physics = flag("physics");
  d.journal = flag("journal");
  d.web = flag("web");
  d.tls = flag("tls");
  d.tokens = flag("tokens");
  return d;
}

/// A braccio-gateway process for a test (see the top of this file). Starts in the constructor
/// (throws std::runtime_error naming the executable, the config and the log's last lines if it
/// does not listen within Options::start_timeout); stops in the destructor, or with stop().
class Gateway {
 public:
  struct Options {
    std::string config;      // a shipped config's name or a path; empty: $BRACCIO_CONFIG, else twin
    std::string executable;  // empty: $BRACCIO_GATEWAY, else braccio-gateway on PATH
    std::string pacing;  // the twin's: max, realtime or a factor; empty: $BRACCIO_PACING, else max
    std::string scene;   // --scene (the cell's scene file); empty: the config's
    std::vector<std::string> set;  // more KEY=VALUE for --set, after the helper's own (they win)
    std::chrono::milliseconds start_timeout = std::chrono::seconds(30);
    std::chrono::milliseconds stop_timeout = std::chrono::seconds(10);  // then SIGKILL
  };

  Gateway() : Gateway(Options()) {}
  explicit Gateway(const std::string& config) : Gateway(options_for(config)) {}
  explicit Gateway(Options options) : options_(std::move(options)) { start(); }
  ~Gateway() {
    try {
      stop();
    } catch (...) {
    }
    if (!keep_files_ && !dir_.empty()) {
      std::error_code ec;
      std::filesystem::remove_all(dir_, ec);
    }
  }
  Gateway(const Gateway&) = delete;
  Gateway& operator=(const Gateway&) = delete;

  const std::string& executable() const { return executable_; }
  /// The config as given (a name or a path), and what it runs.
  const std::string& config() const { return config_; }
  const Description& description() const { return description_; }
  /// The command line it was started with.
  const std::vector<std::string>& command() const { return argv_; }
  const std::string& host() const { return host_; }
  std::uint16_t port() const { return port_; }
  pid_t pid() const { return pid_; }
  /// The gateway's stderr (its log), in a temporary directory removed with this Gateway unless
  /// keep_files() was called (GatewayTest calls it when a test fails).
  std::filesystem::path log_path() const { return dir_ / "gateway.log"; }
  std::string log_tail(std::size_t lines = 20) const { return detail::tail(log_path(), lines); }
  void keep_files() { keep_files_ = true; }

  /// A client connected to this gateway (with the token of $BRACCIO_TOKEN or
  /// $BRACCIO_TOKEN_FILE if its config has auth.tokens).
  std::unique_ptr<Client> connect(const std::string& client_name = "braccio-testing") const {
    Client::Options o;
    o.host = host_;
    o.port = port_;
    o.client_name = client_name;
    if (description_.tokens) {
      Client::Options credentials;
      apply_credentials(credentials);
      o.token = credentials.token;
    }
    try {
      return Client::connect(o);
    } catch (const ClientError& e) {
      v1::Error error = e.error();  // its code kept, the message saying which gateway
      error.set_message("connecting to the gateway at " + host_ + ":" + std::to_string(port_) +
                        " (config " + config_ + ", log " + log_path().string() + "): " + e.what());
      throw ClientError(std::move(error));
    }
  }

  /// True until it has exited (and been waited for).
  bool alive() {
    if (exited_ || pid_ <= 0) return false;
    if (const auto s = detail::wait_for(pid_, std::chrono::milliseconds(0))) {
      exited_ = true;
      status_ = *s;
      return false;
    }
    return true;
  }

  /// Sends `signo` (SIGTERM: the gateway ends its jobs and stops) and waits up to
  /// Options::stop_timeout, then SIGKILLs it. Returns its exit code (128 + N if killed by
  /// signal N). Idempotent: later calls return the same.
  int stop(int signo = SIGTERM) {
    if (pid_ > 0 && !exited_) {
      ::kill(pid_, signo);
      auto s = detail::wait_for(pid_, options_.stop_timeout);
      if (!s) {
        killed_ = true;
        ::kill(pid_, SIGKILL);
        s = detail::wait_for(pid_, std::chrono::seconds(10));
      }
      exited_ = true;
      status_ = s.value_or(0);
    }
    stdout_.reset();
    return detail::exit_code(status_);
  }
  /// After stop(), or once alive() is false: "exited with status 0", "killed by signal 9 ..."
  /// (with "after it ignored SIGTERM for N ms" if stop() had to kill it).
  std::string exit_description() const {
    if (!exited_) return "running";
    std::string s = detail::describe_status(status_);
    if (killed_)
      s += " (SIGKILL after it outlived SIGTERM by " +
           std::to_string(options_.stop_timeout.count()) + " ms)";
    return s;
  }

 private:
  static Options options_for(const std::string& config) {
    Options o;
    o.config = config;
    return o;
  }

  [[noreturn]] void fail(const std::string& why) {
    keep_files_ = true;  // the log the message names stays
    if (pid_ > 0 && !exited_) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, &status_, 0);
      exited_ = true;
    }
    throw std::runtime_error("braccio-gateway did not start: " + why +
                             "\n  command: " + detail::join(argv_) + "\n  its log " +
                             log_path().string() + " ends:\n" + log_tail());
  }

  void start() {
    executable_ = find_gateway(options_.executable);
    config_ = !options_.config.empty() ? options_.config : detail::env("BRACCIO_CONFIG");
    if (config_.empty()) config_ = "twin";
    std::vector<std::string> extra;
    if (!options_.scene.empty()) {
      extra.emplace_back("--scene");
      extra.push_back(options_.scene);
    }
    for (const auto& s : options_.set) {
      extra.emplace_back("--set");
      extra.push_back(s);
    }
    description_ = describe(executable_, config_, extra);
    const std::string what = "config " + config_ + " (" + description_.config + ")";
    if (description_.real_arm && detail::env("BRACCIO_ALLOW_HARDWARE") != "1")
      throw std::runtime_error(
          "braccio::testing: " + what +
          " drives a real arm (--describe says real_arm: true), and a test suite must never "
          "move one by accident. To run these tests on the arm, clear its cell and set "
          "BRACCIO_ALLOW_HARDWARE=1.");
    if (description_.tls)
      throw std::runtime_error("braccio::testing: " + what +
                               " serves TLS (listen.tls): TLS configs are not supported by the "
                               "test helper yet; test with a plain config");

    std::string twin_pacing;  // the Mega runs on the wall clock
    if (description_.backend == "twin")
      twin_pacing = pacing();
    else if (!options_.pacing.empty())
      throw std::runtime_error("braccio::testing: a pacing (" + options_.pacing +
                               ") is for the twin, but " + what + " runs the " +
                               description_.backend + " backend");

    const std::string pattern =
        (std::filesystem::temp_directory_path() / "braccio-gateway-XXXXXX").string();
    std::vector<char> buf(pattern.begin(), pattern.end());
    buf.push_back('\0');
    if (::mkdtemp(buf.data()) == nullptr)
      throw std::runtime_error("braccio::testing: cannot make a directory " + pattern + ": " +
                               std::strerror(errno));
    dir_ = buf.data();
    try {
      argv_ = {executable_, "--config", config_, "--port", "0", "--set", "web.enabled=false"};
      if (!twin_pacing.empty()) {
        argv_.emplace_back("--set");
        argv_.push_back("backend.twin.pacing=" + twin_pacing);
      }
      if (description_.journal) {
        argv_.emplace_back("--set");
        argv_.push_back("journal.state_dir=" + (dir_ / "journal").string());
      }
      argv_.insert(argv_.end(), extra.begin(), extra.end());

      detail::Fd log(::open(log_path().c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644));
      if (log.fd < 0)
        throw std::runtime_error("braccio::testing: cannot write " + log_path().string() + ": " +
                                 std::strerror(errno));
      auto [out_r, out_w] = detail::make_pipe();
      pid_ = detail::spawn(argv_, out_w.fd, log.fd);
      out_w.reset();
      stdout_ = std::move(out_r);
      read_listening_line();
    } catch (...) {
      // The constructor throws, so no destructor runs: the directory goes now, unless it holds
      // the log a start failure names (fail() keeps it).
      if (!keep_files_) {
        std::error_code ec;
        std::filesystem::remove_all(dir_, ec);
      }
      throw;
    }
  }

  std::string pacing() const {
    std::string p = !options_.pacing.empty() ? options_.pacing : detail::env("BRACCIO_PACING");
    if (p.empty()) return "max";
    if (p == "max" || p == "realtime") return p;
    char* end = nullptr;
    const double factor = std::strtod(p.c_str(), &end);
    if (end == p.c_str() || *end != '\0' || !(factor > 0.0))
      throw std::runtime_error("braccio::testing: pacing \"" + p + "\" (" +
                               (options_.pacing.empty() ? "$BRACCIO_PACING" : "Options::pacing") +
                               "): give max, realtime, or a factor such as 2.0");
    return p;
  }

  // The first line on its stdout, "listening on ADDRESS:PORT", within the start timeout.
  void read_listening_line() {
    std::string line;
    const auto deadline = std::chrono::steady_clock::now() + options_.start_timeout;
    while (line.empty() || line.back() != '\n') {
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
          deadline - std::chrono::steady_clock::now());
      pollfd p{stdout_.fd, POLLIN, 0};
      const int ready = left.count() > 0 ? ::poll(&p, 1, static_cast<int>(left.count()) + 1) : 0;
      if (ready < 0 && errno == EINTR) continue;
      if (ready <= 0)
        fail("it printed no \"listening on\" line within " +
             std::to_string(options_.start_timeout.count()) + " ms" +
             (line.empty() ? std::string() : " (it printed \"" + line + "\")"));
      char c = 0;
      const ssize_t n = ::read(stdout_.fd, &c, 1);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) {
        if (const auto s = detail::wait_for(pid_, std::chrono::seconds(5))) {
          exited_ = true;
          status_ = *s;
        }
        fail("it " + exit_description() + " before it listened");
      }
      line.push_back(c);
    }
    line.pop_back();
    const std::string prefix = "listening on ";
    const std::size_t colon = line.rfind(':');
    if (line.rfind(prefix, 0) != 0 || colon == std::string::npos || colon < prefix.size())
      fail("its first line was \"" + line + "\", not \"listening on ADDRESS:PORT\"");
    host_ = line.substr(prefix.size(), colon - prefix.size());
    if (host_.size() > 2 && host_.front() == '[' && host_.back() == ']')
      host_ = host_.substr(1, host_.size() - 2);
    if (host_ == "0.0.0.0") host_ = "127.0.0.1";
    if (host_ == "::") host_ = "::1";
    try {
      const int port = std::stoi(line.substr(colon + 1));
      if (port <= 0 || port > 65535) throw std::out_of_range("port");
      port_ = static_cast<std::uint16_t>(port);
    } catch (const std::exception&) {
      fail("its first line \"" + line + "\" has no port");
    }
  }

  Options options_;
  std::string executable_;
  std::string config_;
  Description description_;
  std::vector<std::string> argv_;
  std::filesystem::path dir_;
  detail::Fd stdout_;  // kept open (unread) so that a later print never meets a closed pipe
  std::string host_;
  std::uint16_t port_ = 0;
  pid_t pid_ = -1;
  bool exited_ = false;
  bool killed_ = false;
  int status_ = 0;
  bool keep_files_ = false;
};

/// The configs GatewayTest runs on: $BRACCIO_BACKENDS split at commas ("twin,mega-sim"), else
/// $BRACCIO_CONFIG, else {"twin"}.
inline std::vector<std::string> backends_from_env() {
  std::string list = detail::env("BRACCIO_BACKENDS");
  if (detail::trim(list).empty()) list = detail::env("BRACCIO_CONFIG");
  std::vector<std::string> out;
  std::size_t start = 0;
  while (start <= list.size()) {
    const std::size_t end = std::min(list.find(',', start), list.size());
    std::string item = detail::trim(std::string_view(list).substr(start, end - start));
    if (!item.empty()) out.push_back(std::move(item));
    start = end + 1;
  }
  if (out.empty()) out.emplace_back("twin");
  return out;
}

/// A test name for a config: its name (a path's file name without .yaml) with every character
/// GoogleTest does not allow made '_': "mega-sim" -> "mega_sim".
inline std::string backend_test_name(const ::testing::TestParamInfo<std::string>& info) {
  std::string name = std::filesystem::path(info.param).filename().string();
  for (const char* ext : {".yaml", ".yml"}) {
    const std::string e(ext);
    if (name.size() > e.size() && name.compare(name.size() - e.size(), e.size(), e) == 0)
      name.resize(name.size() - e.size());
  }
  for (char& c : name) {
    if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
  }
  if (name.empty()) name = "config" + std::to_string(info.index);
  return name;
}

namespace detail {

/// Why a backend without capability `name` cannot serve a test: "needs object_poses: the
/// mega-sim backend does not measure it (it predicts it: Capabilities.predicted_object_poses)".
inline std::string unmet(const v1::Capabilities& caps, const std::string& name,
                         const std::string& backend) {
  std::string verb = "measure";
  std::string predicted;
  if (name == "object_poses" && caps.predicted_object_poses()) predicted = "predicted_object_poses";
  if (name == "grasp_state" && caps.predicted_grasp_state()) predicted = "predicted_grasp_state";
  if (name.rfind("predicted_", 0) == 0) verb = "predict";
  if (name == "preflight") verb = "dry-run jobs for";
  std::string s = "needs " + name + ": the " + backend + " backend does not " + verb + " it";
  if (!predicted.empty()) s += " (it predicts it: Capabilities." + predicted + ")";
  return s;
}

inline std::string backend_name(const v1::Welcome& w) {
  switch (w.backend()) {
    case v1::BACKEND_KIND_TWIN:
      return "twin";
    case v1::BACKEND_KIND_MEGA:
      return "mega";
    default:
      return "unknown";
  }
}

}  // namespace detail

/// A test with a fresh gateway on the config GetParam() (a backend of backends_from_env(), with
/// BRACCIO_INSTANTIATE_BACKENDS) and client() connected to it. Subclasses that override SetUp or
/// TearDown call these first/last. A gateway that fails to start fails the test; one that does
/// not stop cleanly (exit status 0 on SIGTERM) fails it at TearDown; a failed test keeps the
/// gateway's log and prints its path.
class GatewayTest : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    try {
      gateway_ = std::make_unique<Gateway>(gateway_options());
      // Named after the test (Hello.client_name: at most 64 bytes), as Job.submitted_by shows.
      std::string name = std::string(info->test_suite_name()) + "." + info->name();
      if (name.size() > 64) name = name.substr(name.size() - 64);
      client_ = gateway_->connect(name);
    } catch (const std::exception& e) {
      FAIL() << e.what();
    }
  }
  void TearDown() override {
    if (client_) client_->close();
    client_.reset();
    if (!gateway_) return;
    const int code = gateway_->stop();
    if (code != 0)
      ADD_FAILURE() << "the gateway (config " << gateway_->config() << ") "
                    << gateway_->exit_description() << "; its log " << gateway_->log_path()
                    << " ends:\n"
                    << gateway_->log_tail();
    if (HasFailure()) {
      gateway_->keep_files();
      std::cout << "[   LOG    ] the gateway's log: " << gateway_->log_path().string() << "\n";
    }
    gateway_.reset();
  }

  /// The options of the gateway SetUp starts: override to give a scene, --set, a pacing ...
  virtual Gateway::Options gateway_options() const {
    Gateway::Options o;
    o.config = GetParam();
    return o;
  }

  Client& client() { return *client_; }
  Gateway& gateway() { return *gateway_; }
  /// The config this test runs on, as given ("twin", "mega-sim", a path).
  const std::string& backend() const { return GetParam(); }

 private:
  std::unique_ptr<Gateway> gateway_;
  std::unique_ptr<Client> client_;
};

}  // namespace braccio::testing

/// In a GatewayTest's test (or its SetUp): skips the test unless the backend has `capability`,
/// a field of proto Capabilities (measured_joints, object_poses, grasp_state, gripper_pose,
/// predicted_object_poses, predicted_grasp_state, preflight); a misspelt one does not compile.
#define BRACCIO_NEEDS(capability)                                                                \
  switch (0)                                                                                     \
  case 0:                                                                                        \
  default:                                                                                       \
    if (this->client().welcome().capabilities().capability()) {                                  \
    } else                                                                                       \
      GTEST_SKIP() << ::braccio::testing::detail::unmet(this->client().welcome().capabilities(), \
                                                        #capability, this->backend())

/// The same for any braccio::Client `client` (the backend named by its Welcome: twin or mega).
#define BRACCIO_CLIENT_NEEDS(client, capability)          \
  switch (0)                                              \
  case 0:                                                 \
  default:                                                \
    if ((client).welcome().capabilities().capability()) { \
    } else                                                \
      GTEST_SKIP() << ::braccio::testing::detail::unmet(  \
          (client).welcome().capabilities(), #capability, \
          ::braccio::testing::detail::backend_name((client).welcome()))

/// Runs every TEST_P of `suite` (a GatewayTest) once per config of backends_from_env(), each
/// test's name ending with its config: MyTest.PutsTheBallDown/mega_sim.
#define BRACCIO_INSTANTIATE_BACKENDS(suite)                                              \
  INSTANTIATE_TEST_SUITE_P(Backends, suite,                                              \
                           ::testing::ValuesIn(::braccio::testing::backends_from_env()), \
                           ::braccio::testing::backend_test_name)
