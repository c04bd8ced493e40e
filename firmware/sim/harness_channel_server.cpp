#include "harness_channel_server.hpp"

#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <string>

namespace braccio::mega_sim {

HarnessChannelServer::HarnessChannelServer(const std::filesystem::path& path) : path_(path) {
  sockaddr_un address{};
  address.sun_family = AF_UNIX;
  const std::string text = path.string();
  if (text.size() >= sizeof address.sun_path) {
    throw std::runtime_error("--channel " + text + ": longer than " +
                             std::to_string(sizeof address.sun_path - 1) +
                             " bytes, the most a Unix socket's path may have");
  }
  std::memcpy(address.sun_path, text.c_str(), text.size() + 1);
  std::error_code ignored;
  std::filesystem::remove(path, ignored);
  listen_fd_ = ::socket(AF_UNIX, SOCK_SEQPACKET | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
  if (listen_fd_ < 0 ||
      ::bind(listen_fd_, reinterpret_cast<const sockaddr*>(&address), sizeof address) != 0 ||
      ::listen(listen_fd_, 2) != 0) {
    const std::string why = std::strerror(errno);
    if (listen_fd_ >= 0) ::close(listen_fd_);
    throw std::runtime_error("cannot listen on the side channel " + text + ": " + why);
  }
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
