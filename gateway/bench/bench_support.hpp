#pragma once
// Helpers shared by the gateway's benchmarks: a braccio-gateway child process (optionally
// pinned to a CPU), CPU pinning, loopback sockets, percentiles and a light reader of the
// Telemetry fields the benchmarks need.

#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <sched.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <stdexcept>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

namespace braccio::bench {

inline std::uint64_t unix_ns() {
  return static_cast<std::uint64_t>(std::chrono::duration_cast<std::chrono::nanoseconds>(
                                        std::chrono::system_clock::now().time_since_epoch())
                                        .count());
}

inline std::uint64_t mono_ns() {
  return static_cast<std::uint64_t>(std::chrono::duration_cast<std::chrono::nanoseconds>(
                                        std::chrono::steady_clock::now().time_since_epoch())
                                        .count());
}

/// Pins the calling thread (pid 0) or process `pid` to `cpu`; false if it cannot.
inline bool pin_to_cpu(int cpu, pid_t pid = 0) {
  if (cpu < 0) return true;
  cpu_set_t set;
  CPU_ZERO(&set);
  CPU_SET(cpu, &set);
  return sched_setaffinity(pid, sizeof set, &set) == 0;
}

inline int cpu_count() { return static_cast<int>(std::thread::hardware_concurrency()); }

/// Raises RLIMIT_NOFILE's soft limit to the hard limit; returns the new soft limit.
inline rlim_t raise_nofile_limit() {
  rlimit r{};
  if (getrlimit(RLIMIT_NOFILE, &r) != 0) return 0;
  if (r.rlim_cur < r.rlim_max) {
    r.rlim_cur = r.rlim_max;
    setrlimit(RLIMIT_NOFILE, &r);
    getrlimit(RLIMIT_NOFILE, &r);
  }
  return r.rlim_cur;
}

[[noreturn]] inline void fail(const std::string& what) {
  throw std::runtime_error(what +
                           (errno ? std::string(": ") + std::strerror(errno) : std::string()));
}

/// A child process with its stdout piped to us; killed (SIGTERM, then SIGKILL) on destruction.
class ChildProcess {
 public:
  /// Starts argv[0] with `argv`, pinned to `cpu` (-1: anywhere), stdout piped, stderr kept
  /// (or sent to /dev/null if `quiet`).
  ChildProcess(const std::vector<std::string>& argv, int cpu, bool quiet = false) {
    int out[2];
    if (pipe(out) != 0) fail("pipe");
    pid_ = fork();
    if (pid_ < 0) fail("fork");
    if (pid_ == 0) {
      if (cpu >= 0) pin_to_cpu(cpu);
      dup2(out[1], STDOUT_FILENO);
      if (quiet) {
        const int dn = open("/dev/null", O_WRONLY);
        if (dn >= 0) dup2(dn, STDERR_FILENO);
      }
      close(out[0]);
      close(out[1]);
      std::vector<char*> args;
      for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
      args.push_back(nullptr);
      execv(args[0], args.data());
      _exit(127);
    }
    close(out[1]);
    stdout_ = fdopen(out[0], "r");
  }
  ~ChildProcess() { stop(); }
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;

  pid_t pid() const { return pid_; }
  /// The next line of the child's stdout ("" at its end).
  std::string read_line() {
    char line[512];
    if (!stdout_ || !std::fgets(line, sizeof line, stdout_)) return {};
    return line;
  }
  void stop() {
    if (pid_ <= 0) return;
    kill(pid_, SIGTERM);
    for (int i = 0; i < 300; ++i) {
      if (waitpid(pid_, nullptr, WNOHANG) == pid_) {
        pid_ = -1;
        break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    if (pid_ > 0) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
      pid_ = -1;
    }
    if (stdout_) std::fclose(stdout_), stdout_ = nullptr;
  }

 private:
  pid_t pid_ = -1;
  std::FILE* stdout_ = nullptr;
};

/// braccio-gateway --config CONFIG --port 0 [--log-level LEVEL], its port read from the
/// "listening on ADDRESS:PORT" line.
class GatewayChild {
 public:
  GatewayChild(const std::string& exe, const std::string& config, int cpu,
               const std::string& log_level = "warn")
      : child_({exe, "--config", config, "--port", "0", "--log-level", log_level}, cpu) {
    const std::string s = child_.read_line();
    const auto colon = s.rfind(':');
    if (s.rfind("listening on ", 0) != 0 || colon == std::string::npos) {
      throw std::runtime_error("braccio-gateway (" + exe + ") did not start: '" + s + "'");
    }
    port_ = static_cast<std::uint16_t>(std::stoi(s.substr(colon + 1)));
  }
  std::uint16_t port() const { return port_; }
  pid_t pid() const { return child_.pid(); }
  void stop() { child_.stop(); }

 private:
  ChildProcess child_;
  std::uint16_t port_ = 0;
};

/// A blocking TCP connection to 127.0.0.1:port with TCP_NODELAY; -1 on failure.
inline int connect_loopback(std::uint16_t port, int rcvbuf = 0) {
  const int fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return -1;
  if (rcvbuf > 0) setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof rcvbuf);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(port);
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    close(fd);
    return -1;
  }
  const int one = 1;
  setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
  return fd;
}

/// A listening socket on 127.0.0.1 and an OS-chosen port.
inline int listen_loopback(std::uint16_t& port) {
  const int fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  const int one = 1;
  setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = 0;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) fail("bind");
  if (listen(fd, 4096) != 0) fail("listen");
  socklen_t len = sizeof a;
  getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  port = ntohs(a.sin_port);
  return fd;
}

/// A free loopback port (bound then released: the caller should use it at once).
inline std::uint16_t free_port() {
  std::uint16_t port = 0;
  const int fd = listen_loopback(port);
  close(fd);
  return port;
}

inline void write_all(int fd, std::string_view bytes) {
  while (!bytes.empty()) {
    const ssize_t n = ::send(fd, bytes.data(), bytes.size(), MSG_NOSIGNAL);
    if (n < 0) {
      if (errno == EINTR) continue;
      fail("send");
    }
    bytes.remove_prefix(static_cast<std::size_t>(n));
  }
}

/// Percentile (0..100) of `v`, nearest rank; sorts v.
inline double percentile(std::vector<double>& v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  std::size_t k = static_cast<std::size_t>(p / 100.0 * static_cast<double>(v.size()));
  if (k >= v.size()) k = v.size() - 1;
  return v[k];
}

// ---------------------------------------------------------------------------------------------
// Protobuf wire reading, just enough to take seq and sent_unix_ns out of a ServerMessage's
// Telemetry without a full parse (the clients must stay cheaper than the servers they measure).

inline bool read_varint(const unsigned char*& p, const unsigned char* end, std::uint64_t& v) {
  v = 0;
  for (int shift = 0; shift < 64 && p < end; shift += 7) {
    const unsigned char b = *p++;
    v |= static_cast<std::uint64_t>(b & 0x7f) << shift;
    if (!(b & 0x80)) return true;
  }
  return false;
}

inline bool skip_field(const unsigned char*& p, const unsigned char* end, std::uint64_t wire) {
  std::uint64_t v = 0;
  switch (wire) {
    case 0:
      return read_varint(p, end, v);
    case 1:
      if (end - p < 8) return false;
      p += 8;
      return true;
    case 2:
      if (!read_varint(p, end, v) || static_cast<std::uint64_t>(end - p) < v) return false;
      p += v;
      return true;
    case 5:
      if (end - p < 4) return false;
      p += 4;
      return true;
    default:
      return false;
  }
}

struct TelemetryStamp {
  std::uint64_t seq = 0;
  std::uint64_t sent_unix_ns = 0;
  bool ok = false;
};

/// From a ServerMessage body: its Telemetry's seq (1) and sent_unix_ns (4), if it is one.
inline TelemetryStamp telemetry_stamp(const unsigned char* p, const unsigned char* end) {
  TelemetryStamp s;
  while (p < end) {
    std::uint64_t key = 0;
    if (!read_varint(p, end, key)) return s;
    if ((key >> 3) == 21 && (key & 7) == 2) {
      std::uint64_t len = 0;
      if (!read_varint(p, end, len) || static_cast<std::uint64_t>(end - p) < len) return s;
      const unsigned char* q = p;
      const unsigned char* qend = p + len;
      while (q < qend) {
        std::uint64_t k = 0;
        if (!read_varint(q, qend, k)) return s;
        if ((k >> 3) == 1 && (k & 7) == 0) {
          if (!read_varint(q, qend, s.seq)) return s;
        } else if ((k >> 3) == 4 && (k & 7) == 0) {
          if (!read_varint(q, qend, s.sent_unix_ns)) return s;
        } else if (!skip_field(q, qend, k & 7)) {
          return s;
        }
      }
      s.ok = true;
      return s;
    }
    if (!skip_field(p, end, key & 7)) return s;
  }
  return s;
}

}  // namespace braccio::bench
