#pragma once
// The harness's end of the side channel (firmware/sim/HARNESS_CHANNEL.md): a Unix-domain
// SOCK_SEQPACKET socket listening at a path, one client at a time (a new one replaces the old),
// one record per packet. Never blocks the emulator: a client that does not keep up loses
// records (counted), a client that went away is dropped and the next one taken.

#include <cstdint>
#include <filesystem>
#include <stdexcept>
#include <vector>

#include "braccio/harness/records.hpp"

namespace braccio::mega_sim {

class HarnessChannelServer {
 public:
  /// Listens at `path` (an existing socket there is replaced); throws std::runtime_error naming
  /// the path and why it cannot.
  explicit HarnessChannelServer(const std::filesystem::path& path);
  ~HarnessChannelServer();  // closes and removes the socket
  HarnessChannelServer(const HarnessChannelServer&) = delete;
  HarnessChannelServer& operator=(const HarnessChannelServer&) = delete;

  /// Takes a waiting client, then sends `record` to the client there is, if any.
  void publish(const gateway::HarnessRecord& record);

  const std::filesystem::path& path() const { return path_; }
  std::uint64_t sent() const { return sent_; }
  std::uint64_t dropped() const { return dropped_; }  // the client's buffer was full

 private:
  void accept_waiting();

  std::filesystem::path path_;
  int listen_fd_ = -1;
  int client_fd_ = -1;
  std::uint64_t sent_ = 0;
  std::uint64_t dropped_ = 0;
};

/// The harness's control socket (--control PATH; HARNESS_CHANNEL.md): the gateway's control
/// records (HarnessControl), one per packet, from any number of short connections. Never blocks:
/// take() returns what has arrived since the last call.
class HarnessControlServer {
 public:
  /// Listens at `path` (an existing socket there is replaced); throws std::runtime_error naming
  /// the path and why it cannot.
  explicit HarnessControlServer(const std::filesystem::path& path);
  ~HarnessControlServer();  // closes and removes the socket
  HarnessControlServer(const HarnessControlServer&) = delete;
  HarnessControlServer& operator=(const HarnessControlServer&) = delete;

  /// The records received since the last call, in order; a malformed one is printed on stderr
  /// with why, and skipped.
  std::vector<gateway::HarnessControl> take();
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
  int listen_fd_ = -1;
  std::vector<int> clients_;
};

}  // namespace braccio::mega_sim
