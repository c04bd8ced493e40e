#include "braccio/backends/mega/harness_channel.hpp"

#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>

#include "braccio/model/servo_calibration.hpp"

namespace braccio::gateway {
namespace {

// A pulse is timed to 0.5 us (0.05 degree) and the firmware rounds to 0.01 degree.
constexpr double kPulseResolutionDeg = 0.06;

}  // namespace

std::optional<std::string> send_harness_control(const std::filesystem::path& socket_path,
                                                const HarnessControl& control) {
  sockaddr_un address{};
  address.sun_family = AF_UNIX;
  const std::string path = socket_path.string();
  if (path.empty()) return std::string("the emulator has no control socket");
  if (path.size() >= sizeof address.sun_path)
    return "the emulator's control socket path " + path + " is too long";
  std::memcpy(address.sun_path, path.c_str(), path.size() + 1);
  std::vector<std::uint8_t> bytes;
  try {
    bytes = encode_harness_control(control);
  } catch (const HarnessChannelError& e) {
    return std::string(e.what());
  }
  const int fd = ::socket(AF_UNIX, SOCK_SEQPACKET | SOCK_CLOEXEC, 0);
  if (fd < 0) return std::string("socket: ") + std::strerror(errno);
  std::optional<std::string> why;
  if (::connect(fd, reinterpret_cast<const sockaddr*>(&address), sizeof address) != 0) {
    why = "cannot reach the emulator's control socket " + path + ": " + std::strerror(errno) +
          " (is it restarting after a lost link?)";
  } else if (::send(fd, bytes.data(), bytes.size(), MSG_NOSIGNAL) !=
             static_cast<ssize_t>(bytes.size())) {
    why = "the emulator's control socket " + path + " took no record: " + std::strerror(errno);
  }
  ::close(fd);
  return why;
}

HarnessChannel::HarnessChannel(const std::filesystem::path& socket_path) : path_(socket_path) {
  sockaddr_un address{};
  address.sun_family = AF_UNIX;
  const std::string path = socket_path.string();
  if (path.size() >= sizeof address.sun_path) {
    throw HarnessChannelError("the harness channel's path " + path + " is longer than " +
                              std::to_string(sizeof address.sun_path - 1) + " bytes");
  }
  std::memcpy(address.sun_path, path.c_str(), path.size() + 1);
  fd_ = ::socket(AF_UNIX, SOCK_SEQPACKET | SOCK_CLOEXEC, 0);
  if (fd_ < 0) throw HarnessChannelError(std::string("socket: ") + std::strerror(errno));
  if (::connect(fd_, reinterpret_cast<const sockaddr*>(&address), sizeof address) != 0) {
    const std::string reason = std::strerror(errno);
    ::close(fd_);
    throw HarnessChannelError("cannot connect to the emulator's side channel " + path + ": " +
                              reason);
  }
  opened_at_ = std::chrono::steady_clock::now();
  thread_ = std::thread([this] { read_loop(); });
}

HarnessChannel::~HarnessChannel() {
  stop_ = true;
  ::shutdown(fd_, SHUT_RDWR);  // wakes the reader's poll
  if (thread_.joinable()) thread_.join();
  ::close(fd_);
}

void HarnessChannel::read_loop() {
  std::vector<std::uint8_t> buffer(8192);
  while (!stop_) {
    pollfd p{fd_, POLLIN, 0};
    const int ready = ::poll(&p, 1, 100);
    if (ready < 0 && errno == EINTR) continue;
    if (ready <= 0) continue;
    const ssize_t n = ::recv(fd_, buffer.data(), buffer.size(), MSG_DONTWAIT | MSG_TRUNC);
    if (n < 0 && (errno == EAGAIN || errno == EINTR)) continue;
    if (n <= 0) return;  // the harness closed it: records go stale, fill() says so
    std::string why;
    auto record = static_cast<std::size_t>(n) <= buffer.size()
                      ? decode_harness_record(buffer.data(), static_cast<std::size_t>(n), &why)
                      : std::nullopt;
    if (!record) {
      ++malformed_;
      continue;
    }
    ++received_;
    std::lock_guard lock(mutex_);
    latest_ = std::move(*record);
    latest_at_ = std::chrono::steady_clock::now();
  }
}

std::optional<HarnessChannel::Latest> HarnessChannel::latest() const {
  std::lock_guard lock(mutex_);
  if (!latest_) return std::nullopt;
  return Latest{*latest_, std::chrono::steady_clock::now() - latest_at_};
}

void HarnessChannel::fill(const model::ArmModel& model, BackendState& state,
                          const std::deque<Setpoint>& recently_played) const {
  const auto latest = this->latest();
  auto unhealthy = [&](const std::string& why) {
    if (!state.healthy) return;
    state.healthy = false;
    state.fault = why;
  };
  if (!latest) {
    // Its first frame comes within 20 ms of the connection; only a silence past that is a fault.
    if (std::chrono::steady_clock::now() - opened_at_ > kStaleAfter)
      unhealthy("the emulator's twin has reported nothing on " + path_.string());
    return;
  }
  const HarnessRecord& r = latest->record;
  if (r.pulsed) {
    for (auto it = recently_played.rbegin(); it != recently_played.rend(); ++it) {
      bool same = true;
      for (int i = 0; i < model::kJointCount; ++i)
        same = same && std::abs(it->servo_deg[i] - r.pulsed_deg[i]) < kPulseResolutionDeg;
      if (same) {
        state.executed_seq = it->seq;
        state.commanded = it->servo_deg;
        break;
      }
    }
  }
  state.measured = model::joints_to_servo(model, r.measured);
  state.gripper_opening_m = r.gripper_opening_m;
  state.X_WG = r.X_WG;
  state.objects.clear();
  for (const HarnessObject& o : r.objects) state.objects.push_back({o.name, o.X_WO, o.grasp});
  const auto age_ms = std::chrono::duration_cast<std::chrono::milliseconds>(latest->age).count();
  if (latest->age > kStaleAfter) {
    unhealthy("the emulator's twin has reported nothing for " + std::to_string(age_ms) + " ms");
  } else if (!r.twin_ok) {
    unhealthy("the emulator's twin has faulted: " + r.twin_fault);
  } else if (r.servo_power < 0.999) {
    char text[160];
    std::snprintf(text, sizeof text,
                  "the servos were powered for %.0f %% of the last frame (pin 12 low: the arm is "
                  "limp or weak)",
                  100.0 * r.servo_power);
    unhealthy(text);
  }
}

}  // namespace braccio::gateway
