// The gateway's memory as a whole (limits.max_total_pending_bytes, memory_budget.hpp), measured
// in a real braccio-gateway process's RSS: clients that hoard are shed, clients that read are
// served throughout. (The attack of issue 20: 300 clients that each send seven 1 MB Pings and
// never read held 1.49 GB of RSS, each under its own max_pending_bytes.)
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include "braccio/common/build_paths.hpp"
#include "gateway_process.hpp"
#include "test_support.hpp"

namespace braccio::testing {
namespace {

using namespace std::chrono_literals;

constexpr std::uint64_t kBound = 64ull << 20;

// A field of /proc/PID/status ("VmRSS", "VmHWM") in bytes.
std::uint64_t proc_status_bytes(pid_t pid, const std::string& field) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind(field + ":", 0) == 0) return std::stoull(line.substr(field.size() + 1)) * 1024;
  }
  return 0;
}

// A client that sends and never reads: plain non-blocking sends, and a send the gateway ended
// (it shed this client) is no failure.
class Hoarder {
 public:
  explicit Hoarder(std::uint16_t port) : fd_(::socket(AF_INET, SOCK_STREAM, 0)) {
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(port);
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    ok_ = fd_ >= 0 && ::connect(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
  }
  ~Hoarder() {
    if (fd_ >= 0) ::close(fd_);
  }
  Hoarder(const Hoarder&) = delete;
  Hoarder& operator=(const Hoarder&) = delete;
  bool connected() const { return ok_; }

  /// Sends all of `bytes` unless the gateway closes first; false then (or past the deadline).
  bool send_all(const std::string& bytes, std::chrono::steady_clock::time_point deadline) {
    std::size_t off = 0;
    while (off < bytes.size()) {
      if (!wait_ready(fd_, POLLOUT, deadline)) return false;
      const ssize_t n =
          ::send(fd_, bytes.data() + off, bytes.size() - off, MSG_NOSIGNAL | MSG_DONTWAIT);
      if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR)) continue;
      if (n <= 0) return false;
      off += static_cast<std::size_t>(n);
    }
    return true;
  }

 private:
  int fd_;
  bool ok_ = false;
};

std::string write_config(const std::filesystem::path& dir) {
  const std::string assets = build_paths::assets().string();
  const auto file = dir / "memory-bound.yaml";
  std::ofstream(file) << "log: {level: error}\n"
                      << "arm: {urdf: " << assets << "/braccio.urdf}\n"
                      << "backend: {kind: twin, twin: {scene: " << assets
                      << "/scenes/default.yaml, pacing: max}}\n"
                      << "limits: {max_total_pending_bytes: " << kBound << "}\n";
  return file.string();
}

TEST(MemoryBound, HoardingClientsAreShedAtTheGatewayWideBoundAndAReaderIsServedThroughout) {
  const auto dir =
      std::filesystem::temp_directory_path() / ("braccio-memory-bound-" + std::to_string(getpid()));
  std::filesystem::create_directories(dir);
  GatewayProcess gateway(build_paths::gateway(), write_config(dir));
  RawConnection reader(gateway.port());
  reader.hello("reader");
  const std::optional<v1::ServerMessage> welcome = reader.receive();
  ASSERT_TRUE(welcome && welcome->has_welcome());
  const std::uint64_t start_rss = proc_status_bytes(gateway.pid(), "VmRSS");
  ASSERT_GT(start_rss, 0u);

  // The reader pings all along and reads every answer.
  std::atomic<bool> done{false};
  std::atomic<int> answered{0};
  std::atomic<int> unanswered{0};
  std::thread reading([&] {
    for (std::uint64_t id = 2; !done; ++id) {
      v1::ClientMessage ping;
      ping.set_request_id(id);
      ping.mutable_ping()->set_payload(std::string(1000, 'r'));
      reader.send(ping);
      const std::optional<v1::ServerMessage> pong = reader.receive(10s);
      (pong && pong->has_pong() && pong->request_id() == id ? answered : unanswered)++;
      std::this_thread::sleep_for(20ms);
    }
  });

  std::string hello_and_pings;
  {
    v1::ClientMessage hello;
    hello.set_request_id(1);
    hello.mutable_hello()->set_protocol_version(1);
    hello.mutable_hello()->set_client_name("hoarder");
    hello_and_pings = gateway::encode_wire_frame(hello);
    v1::ClientMessage ping;
    ping.mutable_ping()->set_payload(std::string(1'000'000, 'p'));
    for (int i = 0; i < 7; ++i) {
      ping.set_request_id(10 + static_cast<std::uint64_t>(i));
      hello_and_pings += gateway::encode_wire_frame(ping);
    }
  }
  std::vector<std::unique_ptr<Hoarder>> hoarders;
  int sent_whole = 0;
  const auto deadline = std::chrono::steady_clock::now() + 60s;
  for (int i = 0; i < 300; ++i) {
    hoarders.push_back(std::make_unique<Hoarder>(gateway.port()));
    ASSERT_TRUE(hoarders.back()->connected()) << "client " << i;
    if (hoarders.back()->send_all(hello_and_pings, deadline)) ++sent_whole;
  }
  std::this_thread::sleep_for(500ms);  // the last Pongs made and queued
  const std::uint64_t peak = proc_status_bytes(gateway.pid(), "VmHWM");
  done = true;
  reading.join();

  const double mib = 1.0 / (1 << 20);
  std::printf(
      "gateway RSS: %.1f MiB at the start, peak %.1f MiB with 300 hoarders (%d sent all "
      "7 MB); bound %.0f MiB\n",
      static_cast<double>(start_rss) * mib, static_cast<double>(peak) * mib, sent_whole,
      static_cast<double>(kBound) * mib);
  // The bound, the Pings being parsed and the Pongs being made at the moment of the peak (a few
  // MB), and the allocator's slack.
  EXPECT_LT(peak, start_rss + kBound + (64ull << 20))
      << "peak RSS " << static_cast<double>(peak) * mib << " MiB from "
      << static_cast<double>(start_rss) * mib << " MiB";
  EXPECT_GT(sent_whole, 0);
  EXPECT_GT(answered.load(), 0);
  EXPECT_EQ(unanswered.load(), 0) << "the client that reads was not served throughout";
  v1::ClientMessage last;
  last.set_request_id(99999);
  last.mutable_ping();
  reader.send(last);
  const std::optional<v1::ServerMessage> pong = reader.receive();
  EXPECT_TRUE(pong && pong->has_pong()) << "the reader was dropped";
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace braccio::testing
