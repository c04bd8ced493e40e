#pragma once
// Helpers for tests that speak to a gateway over TCP: a raw socket for frames a well-behaved
// client would never send, and job builders.
//
// Every read and write here has a deadline (poll() on the socket, never a blocking call that
// could wait for ever); one that passes fails the test with a message saying what was awaited.

#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <stdio.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>

#include "braccio/api.hpp"
#include "braccio/api/wire_frame.hpp"

namespace braccio::testing {

/// Waits until `fd` is ready for `events` (POLLIN or POLLOUT) or `deadline` passes; true if
/// ready (or hung up / in error, which the read or write then reports).
inline bool wait_ready(int fd, short events, std::chrono::steady_clock::time_point deadline) {
  while (true) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
        deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) return false;
    pollfd p{fd, events, 0};
    const int n = ::poll(&p, 1, static_cast<int>(left.count()) + 1);
    if (n > 0) return true;
    if (n < 0 && errno != EINTR) return true;  // let the read or write say what is wrong
  }
}

class RawConnection {
 public:
  static constexpr std::chrono::milliseconds kTimeout{5000};

  explicit RawConnection(std::uint16_t port) {
    fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
    if (fd_ < 0) throw std::runtime_error(std::string("socket: ") + std::strerror(errno));
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(port);
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (::connect(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
      const std::string why = std::strerror(errno);
      ::close(fd_);
      throw std::runtime_error("connect to 127.0.0.1:" + std::to_string(port) + ": " + why);
    }
  }
  ~RawConnection() {
    if (fd_ >= 0) ::close(fd_);
  }
  RawConnection(const RawConnection&) = delete;
  RawConnection& operator=(const RawConnection&) = delete;

  /// Sends every byte within `timeout`; a failure or a timeout fails the test.
  void send_bytes(const std::string& bytes, std::chrono::milliseconds timeout = kTimeout) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    std::size_t off = 0;
    while (off < bytes.size()) {
      if (!wait_ready(fd_, POLLOUT, deadline)) {
        ADD_FAILURE() << "could not send " << bytes.size() - off << " of " << bytes.size()
                      << " bytes to the gateway within " << timeout.count() << " ms";
        return;
      }
      const ssize_t n =
          ::send(fd_, bytes.data() + off, bytes.size() - off, MSG_NOSIGNAL | MSG_DONTWAIT);
      if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR)) continue;
      if (n <= 0) {
        ADD_FAILURE() << "send to the gateway failed: " << std::strerror(errno);
        return;
      }
      off += static_cast<std::size_t>(n);
    }
  }
  void send(const v1::ClientMessage& m) { send_bytes(gateway::encode_wire_frame(m)); }

  /// The next whole ServerMessage (telemetry skipped), or empty if the gateway closed the
  /// connection or sent something unreadable. No message within `timeout` fails the test (and
  /// returns empty): a timeout is never taken for a close.
  std::optional<v1::ServerMessage> receive(std::chrono::milliseconds timeout = kTimeout) {
    const Next n = next(timeout);
    if (n.outcome == Outcome::kTimeout)
      ADD_FAILURE() << "no message from the gateway within " << timeout.count() << " ms";
    if (n.outcome == Outcome::kBad) ADD_FAILURE() << "the gateway sent an unreadable frame";
    return n.message;
  }

  /// True once the gateway has closed the connection (end of stream, or reset), with no
  /// message but telemetry before it; a message first, or nothing within `timeout`, fails the
  /// test.
  bool closed_by_peer(std::chrono::milliseconds timeout = kTimeout) {
    const Next n = next(timeout);
    switch (n.outcome) {
      case Outcome::kClosed:
        return true;
      case Outcome::kMessage:
        ADD_FAILURE() << "expected the connection to close, got " << n.message->DebugString();
        return false;
      case Outcome::kTimeout:
        ADD_FAILURE() << "the gateway did not close the connection within " << timeout.count()
                      << " ms";
        return false;
      case Outcome::kBad:
        ADD_FAILURE() << "the gateway sent an unreadable frame";
        return false;
    }
    return false;
  }

  void hello(const std::string& name = "raw", std::uint32_t protocol_version = 1,
             const std::string& token = {}) {
    v1::ClientMessage m;
    m.set_request_id(1);
    m.mutable_hello()->set_client_name(name);
    m.mutable_hello()->set_protocol_version(protocol_version);
    m.mutable_hello()->set_token(token);
    send(m);
  }

 private:
  enum class Outcome { kMessage, kClosed, kTimeout, kBad };
  struct Next {
    Outcome outcome;
    std::optional<v1::ServerMessage> message;
  };

  Next next(std::chrono::milliseconds timeout) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (true) {
      std::string_view data(pending_);
      const auto st = decoder_.next(data);
      pending_ = std::string(data);
      if (st == gateway::WireFrameDecoder::Status::kFrame) {
        v1::ServerMessage m;
        if (!m.ParseFromString(decoder_.body())) return {Outcome::kBad, std::nullopt};
        if (m.has_telemetry()) continue;
        return {Outcome::kMessage, std::move(m)};
      }
      if (st != gateway::WireFrameDecoder::Status::kNeedMore) return {Outcome::kBad, std::nullopt};
      if (!wait_ready(fd_, POLLIN, deadline)) return {Outcome::kTimeout, std::nullopt};
      std::array<char, 4096> buf;
      const ssize_t n = ::recv(fd_, buf.data(), buf.size(), MSG_DONTWAIT);
      if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR)) continue;
      if (n <= 0) return {Outcome::kClosed, std::nullopt};  // end of stream, or reset
      pending_.append(buf.data(), static_cast<std::size_t>(n));
    }
  }

  int fd_ = -1;
  gateway::WireFrameDecoder decoder_{64u << 20};
  std::string pending_;
};

inline v1::PointMm point(double x, double y, double z) {
  v1::PointMm p;
  p.set_x_mm(x);
  p.set_y_mm(y);
  p.set_z_mm(z);
  return p;
}

inline v1::JobSpec pick_place(v1::PointMm pick, v1::PointMm place, v1::ObjectKind object) {
  v1::JobSpec s;
  *s.mutable_pick_place()->mutable_pick() = pick;
  *s.mutable_pick_place()->mutable_place() = place;
  s.mutable_pick_place()->set_object(object);
  return s;
}

inline v1::JobSpec joint_move(std::array<double, 6> servo_deg, double speed_fraction = 0.0) {
  v1::JobSpec s;
  for (double d : servo_deg) s.mutable_joint_move()->add_servo_deg(d);
  s.mutable_joint_move()->set_speed_fraction(speed_fraction);
  return s;
}

inline v1::JobSpec home(double speed_fraction = 0.0) {
  v1::JobSpec s;
  s.mutable_home()->set_speed_fraction(speed_fraction);
  return s;
}

inline v1::JobSpec gripper(double opening_mm, double speed_fraction = 0.0) {
  v1::JobSpec s;
  s.mutable_gripper()->set_opening_mm(opening_mm);
  s.mutable_gripper()->set_speed_fraction(speed_fraction);
  return s;
}

/// A shell command's output (stdout and stderr) and exit status (-1 if it did not exit).
inline std::pair<int, std::string> run_command(const std::string& command) {
  FILE* p = popen((command + " 2>&1").c_str(), "r");
  if (!p) return {-1, "popen failed"};
  std::string out;
  char buf[4096];
  while (std::size_t n = fread(buf, 1, sizeof buf, p)) out.append(buf, n);
  const int status = pclose(p);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, out};
}

}  // namespace braccio::testing
