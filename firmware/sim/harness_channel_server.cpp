#include "harness_channel_server.hpp"

#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <string>

namespace braccio::mega_sim {

namespace {

// A non-blocking SOCK_SEQPACKET socket listening at `path`, for `option` (its messages).
int listen_at(const std::filesystem::path& path, const std::string& option,
              const std::string& what) {
  sockaddr_un address{};
  address.sun_family = AF_UNIX;
  const std::string text = path.string();
  if (text.size() >= sizeof address.sun_path) {
    throw std::runtime_error(option + " " + text + ": longer than " +
                             std::to_string(sizeof address.sun_path - 1) +
                             " bytes, the most a Unix socket's path may have");
  }
  std::memcpy(address.sun_path, text.c_str(), text.size() + 1);
  std::error_code ignored;
  std::filesystem::remove(path, ignored);
  const int fd = ::socket(AF_UNIX, SOCK_SEQPACKET | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
  if (fd < 0 || ::bind(fd, reinterpret_cast<const sockaddr*>(&address), sizeof address) != 0 ||
      ::listen(fd, 4) != 0) {
    const std::string why = std::strerror(errno);
    if (fd >= 0) ::close(fd);
    throw std::runtime_error("cannot listen on the " + what + " " + text + ": " + why);
  }
  return fd;
}

}  // namespace

HarnessChannelServer::HarnessChannelServer(const std::filesystem::path& path)
    : path_(path), listen_fd_(listen_at(path, "--channel", "side channel")) {}

HarnessControlServer::HarnessControlServer(const std::filesystem::path& path)
    : path_(path), listen_fd_(listen_at(path, "--control", "control socket")) {}

HarnessControlServer::~HarnessControlServer() {
  for (int fd : clients_) ::close(fd);
  ::close(listen_fd_);
  std::error_code ignored;
  std::filesystem::remove(path_, ignored);
}

std::vector<gateway::HarnessControl> HarnessControlServer::take() {
  for (;;) {
    const int fd = ::accept4(listen_fd_, nullptr, nullptr, SOCK_NONBLOCK | SOCK_CLOEXEC);
    if (fd < 0) break;  // none waiting
    clients_.push_back(fd);
  }
  std::vector<gateway::HarnessControl> out;
  std::uint8_t buffer[256];
  for (std::size_t k = 0; k < clients_.size();) {
    const ssize_t n = ::recv(clients_[k], buffer, sizeof buffer, MSG_DONTWAIT);
    if (n > 0) {
      std::string why;
      if (auto c = gateway::decode_harness_control(buffer, static_cast<std::size_t>(n), &why)) {
        out.push_back(*c);
      } else {
        std::fprintf(stderr, "braccio-mega-sim: a control record refused: %s\n", why.c_str());
      }
      continue;  // more may be queued on this client
    }
    if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR)) {
      ++k;
      continue;
    }
    ::close(clients_[k]);  // closed by the gateway (its record, if any, already read)
    clients_.erase(clients_.begin() + static_cast<std::ptrdiff_t>(k));
  }
  return out;
}

HarnessChannelServer::~HarnessChannelServer() {
  if (client_fd_ >= 0) ::close(client_fd_);
  ::close(listen_fd_);
  std::error_code ignored;
  std::filesystem::remove(path_, ignored);
}

void HarnessChannelServer::accept_waiting() {
  for (;;) {
    const int fd = ::accept4(listen_fd_, nullptr, nullptr, SOCK_NONBLOCK | SOCK_CLOEXEC);
    if (fd < 0) return;  // none waiting
    if (client_fd_ >= 0) ::close(client_fd_);
    client_fd_ = fd;
  }
}

void HarnessChannelServer::publish(const gateway::HarnessRecord& record) {
  accept_waiting();
  if (client_fd_ < 0) return;
  const std::vector<std::uint8_t> bytes = gateway::encode_harness_record(record);
  const ssize_t n = ::send(client_fd_, bytes.data(), bytes.size(), MSG_DONTWAIT | MSG_NOSIGNAL);
  if (n == static_cast<ssize_t>(bytes.size())) {
    ++sent_;
  } else if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
    ++dropped_;
  } else {
    ::close(client_fd_);  // gone: wait for the next one
    client_fd_ = -1;
  }
}

}  // namespace braccio::mega_sim
