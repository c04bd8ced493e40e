// braccio-fanout-bench: telemetry fan-out at 50 Hz to N clients of one braccio-gateway, the
// gateway pinned to one core and every client on the other (one epoll thread for all the
// sockets); and, in the same run, the peer: mosquitto relaying the same telemetry bytes at
// 50 Hz from one publisher to the same N subscribers, pinned the same way.
//
//   braccio-fanout-bench [--ns 250,500,1000,1500,2000,2500] [--seconds 4] [--idle]
//                        [--gateway EXE] [--config FILE] [--mosquitto EXE] [--no-mqtt]
//
// Per N and per server: frames missed (gaps in the telemetry's seq, which is consecutive in a
// rate's stream), clients that received fewer frames than 50 Hz x the window, and the delivery
// latency (receive time minus the frame's sent_unix_ns, same host clock). By default a job
// runs on the twin during the gateway's window (JointMoves back and forth, realtime pacing);
// --idle measures an idle arm. The server not being measured is stopped (SIGSTOP) so that the
// two never share the server core.
//
// The MQTT side is a minimal MQTT 3.1.1 client written here over raw sockets (CONNECT,
// SUBSCRIBE at QoS 0, PUBLISH at QoS 0) rather than libmosquitto: libmosquitto wants a
// struct and a loop per connection, while this lets both servers' subscribers run in the very
// same epoll loop with the same parser, so that the difference measured is the servers'.
//
// In the gateway's run, --ws-pages WebSocket clients of its web port's /api (default 200, as
// many dashboards, Beast on one io thread on the clients' CPU) subscribe at --ws-rate (20 Hz,
// the dashboard's rate) while the N TCP clients are measured; their row ("gw-ws") counts the
// same way, over a window that starts --seconds' warm-up after they are all subscribed and
// lasts one second longer than the TCP one, so that it covers it. They need a config with the
// web port on (twin.yaml, the default, has it at port 0); --ws-pages 0 leaves them out.

#include <sys/epoll.h>

#include <array>
#include <atomic>
#include <cinttypes>
#include <fstream>
#include <map>
#include <memory>
#include <sstream>

#include <utility>  // before Asio: 1.74's awaitable.hpp uses std::exchange without it

#include <CLI/CLI.hpp>
#include <boost/asio/co_spawn.hpp>
#include <boost/asio/detached.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/use_awaitable.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/websocket.hpp>

#include "bench_support.hpp"
#include "braccio/api.hpp"
#include "braccio/api/wire_frame.hpp"
#include "braccio/client/client.hpp"
#include "braccio/common/build_paths.hpp"

using namespace braccio;
using namespace braccio::bench;

namespace {

constexpr int kRateHz = 50;
constexpr const char* kTopic = "braccio/telemetry";

// --- MQTT 3.1.1, the few packets we need ---------------------------------------------------

void put_remaining_length(std::string& out, std::size_t n) {
  do {
    unsigned char b = n & 0x7f;
    n >>= 7;
    if (n) b |= 0x80;
    out.push_back(static_cast<char>(b));
  } while (n);
}
void put_string(std::string& out, std::string_view s) {
  out.push_back(static_cast<char>(s.size() >> 8));
  out.push_back(static_cast<char>(s.size() & 0xff));
  out.append(s);
}
std::string mqtt_connect(const std::string& client_id) {
  std::string vh;
  put_string(vh, "MQTT");
  vh.push_back(4);     // protocol level 3.1.1
  vh.push_back(0x02);  // clean session
  vh.push_back(0);     // keep-alive 0: off
  vh.push_back(0);
  put_string(vh, client_id);
  std::string p(1, '\x10');
  put_remaining_length(p, vh.size());
  return p + vh;
}
std::string mqtt_subscribe(std::string_view topic) {
  std::string vh;
  vh.push_back(0);
  vh.push_back(1);  // packet id 1
  put_string(vh, topic);
  vh.push_back(0);  // QoS 0
  std::string p(1, '\x82');
  put_remaining_length(p, vh.size());
  return p + vh;
}
std::string mqtt_publish(std::string_view topic, std::string_view payload) {
  std::string p(1, '\x30');
  put_remaining_length(p, 2 + topic.size() + payload.size());
  put_string(p, topic);
  p.append(payload);
  return p;
}

// --- the clients ---------------------------------------------------------------------------

enum class Protocol { kGateway, kMqtt };

struct Conn {
  int fd = -1;
  std::vector<unsigned char> buf = std::vector<unsigned char>(65536);
  std::size_t used = 0;
  std::uint64_t last_seq = 0;
  std::uint64_t received = 0;  // telemetry frames in the window
  std::uint64_t gaps = 0;      // frames skipped (seq jumps) in the window
  std::uint64_t dups = 0;      // seq not increasing
};

struct Result {
  std::size_t n = 0;
  std::size_t connected = 0;  // clients that received telemetry in the window
  std::uint64_t frames = 0;
  std::uint64_t expected = 0;
  std::uint64_t missed = 0;
  std::uint64_t dups = 0;
  std::size_t short_clients = 0;
  std::uint64_t worst_client_missed = 0;
  double p50_ms = 0, p99_ms = 0, p999_ms = 0, max_ms = 0;
  bool ok() const { return connected == n && missed == 0 && short_clients == 0 && p99_ms < 20.0; }
};

/// Takes whole messages out of c.buf; for each telemetry frame calls on_frame(stamp).
template <class F>
void drain(Conn& c, Protocol proto, F&& on_frame) {
  const unsigned char* p = c.buf.data();
  const unsigned char* end = p + c.used;
  while (p < end) {
    const unsigned char* q = p;
    std::uint64_t len = 0;
    if (proto == Protocol::kGateway) {
      if (!read_varint(q, end, len)) break;
      if (static_cast<std::uint64_t>(end - q) < len) break;
      on_frame(telemetry_stamp(q, q + len));
      p = q + len;
    } else {
      const unsigned char type = *q++;
      if (!read_varint(q, end, len)) break;
      if (static_cast<std::uint64_t>(end - q) < len) break;
      if ((type & 0xf0) == 0x30 && len >= 2) {
        const std::size_t tl = (static_cast<std::size_t>(q[0]) << 8) | q[1];
        const unsigned char* payload = q + 2 + tl;
        on_frame(telemetry_stamp(payload, q + len));
      }
      p = q + len;
    }
  }
  const std::size_t left = static_cast<std::size_t>(end - p);
  if (left && p != c.buf.data()) std::memmove(c.buf.data(), p, left);
  c.used = left;
  if (c.used == c.buf.size()) c.buf.resize(c.buf.size() * 2);
}

Result run_clients(Protocol proto, std::uint16_t port, std::size_t n, double warmup_s,
                   double window_s) {
  Result r;
  r.n = n;
  std::vector<Conn> conns(n);
  const int ep = epoll_create1(EPOLL_CLOEXEC);
  std::string hello;
  {
    v1::ClientMessage h;
    h.set_request_id(1);
    h.mutable_hello()->set_client_name("fanout");
    h.mutable_hello()->set_protocol_version(1);
    v1::ClientMessage s;
    s.set_request_id(2);
    s.mutable_subscribe()->set_rate_hz(kRateHz);
    hello = gateway::encode_wire_frame(h) + gateway::encode_wire_frame(s);
  }
  for (std::size_t i = 0; i < n; ++i) {
    Conn& c = conns[i];
    for (int attempt = 0; attempt < 50 && c.fd < 0; ++attempt) {
      c.fd = connect_loopback(port);
      if (c.fd < 0) std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    if (c.fd < 0) fail("connect client " + std::to_string(i));
    write_all(c.fd, proto == Protocol::kGateway
                        ? hello
                        : mqtt_connect("sub" + std::to_string(i)) + mqtt_subscribe(kTopic));
    fcntl(c.fd, F_SETFL, fcntl(c.fd, F_GETFL) | O_NONBLOCK);
    epoll_event ev{};
    ev.events = EPOLLIN;
    ev.data.u64 = i;
    epoll_ctl(ep, EPOLL_CTL_ADD, c.fd, &ev);
  }
  std::vector<float> lat_ms;
  lat_ms.reserve(static_cast<std::size_t>(static_cast<double>(n) * kRateHz * (window_s + 1)));
  const std::uint64_t t0 = unix_ns() + static_cast<std::uint64_t>(warmup_s * 1e9);
  const std::uint64_t t1 = t0 + static_cast<std::uint64_t>(window_s * 1e9);
  std::array<epoll_event, 512> events;
  while (true) {
    const std::uint64_t now0 = unix_ns();
    if (now0 >= t1) break;
    const int k = epoll_wait(ep, events.data(), static_cast<int>(events.size()), 5);
    for (int e = 0; e < k; ++e) {
      Conn& c = conns[events[static_cast<std::size_t>(e)].data.u64];
      const ssize_t got = ::read(c.fd, c.buf.data() + c.used, c.buf.size() - c.used);
      if (got <= 0) {
        if (got == 0 || (errno != EAGAIN && errno != EINTR)) {
          epoll_ctl(ep, EPOLL_CTL_DEL, c.fd, nullptr);
        }
        continue;
      }
      c.used += static_cast<std::size_t>(got);
      const std::uint64_t now = unix_ns();
      const bool in_window = now >= t0 && now < t1;
      drain(c, proto, [&](const TelemetryStamp& s) {
        if (!s.ok) return;
        if (in_window) {
          ++c.received;
          if (c.last_seq != 0) {
            if (s.seq > c.last_seq + 1) c.gaps += s.seq - c.last_seq - 1;
            if (s.seq <= c.last_seq) ++c.dups;
          }
          lat_ms.push_back(static_cast<float>(static_cast<double>(now - s.sent_unix_ns) * 1e-6));
        }
        c.last_seq = s.seq;
      });
    }
  }
  r.expected = static_cast<std::uint64_t>(window_s * kRateHz) * n;
  const std::uint64_t per_client = static_cast<std::uint64_t>(window_s * kRateHz);
  for (Conn& c : conns) {
    if (c.received > 0) ++r.connected;
    r.frames += c.received;
    r.missed += c.gaps;
    r.dups += c.dups;
    r.worst_client_missed = std::max(r.worst_client_missed, c.gaps);
    if (c.received + 2 < per_client) ++r.short_clients;
    close(c.fd);
  }
  close(ep);
  std::vector<double> lat(lat_ms.begin(), lat_ms.end());
  r.p50_ms = percentile(lat, 50);
  r.p99_ms = percentile(lat, 99);
  r.p999_ms = percentile(lat, 99.9);
  r.max_ms = lat.empty() ? 0.0 : lat.back();
  return r;
}

// --- the MQTT publisher ----------------------------------------------------------------------

class Publisher {
 public:
  Publisher(std::uint16_t port, v1::ServerMessage sample, int cpu) : sample_(std::move(sample)) {
    fd_ = connect_loopback(port);
    if (fd_ < 0) fail("publisher connect");
    write_all(fd_, mqtt_connect("publisher"));
    std::array<char, 16> ack;
    if (::read(fd_, ack.data(), 4) != 4 || ack[0] != 0x20) fail("publisher: no CONNACK");
    thread_ = std::thread([this, cpu] {
      pin_to_cpu(cpu);
      run();
    });
  }
  ~Publisher() {
    stop_ = true;
    thread_.join();
    close(fd_);
  }
  void set_active(bool on) { active_ = on; }

 private:
  void run() {
    using clock = std::chrono::steady_clock;
    auto next = clock::now();
    std::uint64_t seq = 0;
    std::string body;
    // The subscribers never send; drain the (empty) input so the socket stays healthy.
    while (!stop_) {
      next += std::chrono::milliseconds(1000 / kRateHz);
      std::this_thread::sleep_until(next);
      if (!active_) continue;
      v1::Telemetry* t = sample_.mutable_telemetry();
      t->set_seq(++seq);
      const std::uint64_t now = unix_ns();
      t->set_wall_time_s(static_cast<double>(now) * 1e-9);
      t->set_sent_unix_ns(now);
      body.clear();
      sample_.SerializeToString(&body);
      write_all(fd_, mqtt_publish(kTopic, body));
    }
  }
  v1::ServerMessage sample_;
  int fd_ = -1;
  std::atomic<bool> stop_{false};
  std::atomic<bool> active_{false};
  std::thread thread_;
};

void print_row(const char* who, const Result& r) {
  std::printf("  %-9s N=%5zu  clients fed %5zu  frames %8" PRIu64 " / %8" PRIu64
              "  missed %6" PRIu64 " (worst client %3" PRIu64 ")  short clients %4zu  dup %4" PRIu64
              "  latency ms p50 %6.2f p99 %7.2f p99.9 %7.2f max %7.2f  %s\n",
              who, r.n, r.connected, r.frames, r.expected, r.missed, r.worst_client_missed,
              r.short_clients, r.dups, r.p50_ms, r.p99_ms, r.p999_ms, r.max_ms,
              r.ok() ? "OK" : "FAIL");
  std::fflush(stdout);
}

// --- WebSocket pages ------------------------------------------------------------------------

/// GatewayChild, and the second line too, "web listening on ADDRESS:PORT" (with `web`).
class GatewayWithWeb {
 public:
  GatewayWithWeb(const std::string& exe, const std::string& config, int cpu, bool web)
      : child_({exe, "--config", config, "--port", "0", "--log-level", "warn"}, cpu) {
    port_ =
        port_of(child_.read_line(), "listening on ", "braccio-gateway (" + exe + ") did not start");
    if (!web) return;
    // A config without the web port prints no second line: do not wait for it for ever.
    std::atomic<bool> read{false};
    std::thread watchdog([&] {
      for (int i = 0; i < 1000 && !read; ++i)
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
      if (!read) kill(child_.pid(), SIGTERM);
    });
    const std::string line = child_.read_line();
    read = true;
    watchdog.join();
    web_port_ = port_of(line, "web listening on ",
                        "no web port: the config (" + config +
                            ") needs web.enabled: true (twin.yaml has it), or give --ws-pages 0");
  }
  std::uint16_t port() const { return port_; }
  std::uint16_t web_port() const { return web_port_; }
  pid_t pid() const { return child_.pid(); }
  void stop() { child_.stop(); }

 private:
  static std::uint16_t port_of(const std::string& line, const std::string& prefix,
                               const std::string& why) {
    const auto colon = line.rfind(':');
    if (line.rfind(prefix, 0) != 0 || colon == std::string::npos)
      throw std::runtime_error(why + ": '" + line + "'");
    return static_cast<std::uint16_t>(std::stoi(line.substr(colon + 1)));
  }
  ChildProcess child_;
  std::uint16_t port_ = 0;
  std::uint16_t web_port_ = 0;
};

/// `pages` WebSocket clients of /api, each with Hello and Subscribe(rate_hz) as the dashboard
/// sends them, on their own io thread. The constructor returns once all are subscribed; the
/// window starts warmup_s later; result() stops them and counts as run_clients does.
class WsPages {
 public:
  WsPages(std::uint16_t port, std::size_t pages, unsigned rate_hz, double warmup_s, double window_s,
          int cpu)
      : pages_(pages), rate_hz_(rate_hz), window_s_(window_s), conns_(pages) {
    v1::ClientMessage hello;
    hello.set_request_id(1);
    hello.mutable_hello()->set_client_name("fanout-ws");
    hello.mutable_hello()->set_protocol_version(1);
    v1::ClientMessage subscribe;
    subscribe.set_request_id(2);
    subscribe.mutable_subscribe()->set_rate_hz(rate_hz);
    hello_ = hello.SerializeAsString();
    subscribe_ = subscribe.SerializeAsString();
    lat_ms_.reserve(
        static_cast<std::size_t>(static_cast<double>(pages) * rate_hz * (window_s + 2)));
    for (std::size_t i = 0; i < pages; ++i) {
      boost::asio::co_spawn(ioc_, page(i, port), [this](std::exception_ptr e) {
        if (e) ++failed_;
        if (++finished_ == pages_) ioc_.stop();
      });
    }
    thread_ = std::thread([this, cpu] {
      pin_to_cpu(cpu);
      ioc_.run();
    });
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
    while (subscribed_ + failed_ < pages_ && std::chrono::steady_clock::now() < deadline)
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    const std::uint64_t t0 = unix_ns() + static_cast<std::uint64_t>(warmup_s * 1e9);
    t1_ = t0 + static_cast<std::uint64_t>((window_s_ + 1.0) * 1e9);
    t0_ = t0;
  }
  ~WsPages() {
    ioc_.stop();
    if (thread_.joinable()) thread_.join();
  }

  Result result() {
    while (unix_ns() < t1_) std::this_thread::sleep_for(std::chrono::milliseconds(10));
    // Each page ends at its first frame past the window; one that gets none is stopped here.
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(2);
    while (finished_ < pages_ && std::chrono::steady_clock::now() < deadline)
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    ioc_.stop();
    thread_.join();
    Result r;
    r.n = pages_;
    const auto per_page = static_cast<std::uint64_t>((window_s_ + 1.0) * rate_hz_);
    r.expected = per_page * pages_;
    for (const Conn& c : conns_) {
      if (c.received > 0) ++r.connected;
      r.frames += c.received;
      r.missed += c.gaps;
      r.dups += c.dups;
      r.worst_client_missed = std::max(r.worst_client_missed, c.gaps);
      if (c.received + 2 < per_page) ++r.short_clients;
    }
    std::vector<double> lat(lat_ms_.begin(), lat_ms_.end());
    r.p50_ms = percentile(lat, 50);
    r.p99_ms = percentile(lat, 99);
    r.p999_ms = percentile(lat, 99.9);
    r.max_ms = lat.empty() ? 0.0 : lat.back();
    if (failed_ > 0)
      std::printf("  gw-ws: %zu pages failed to connect or were closed\n", failed_.load());
    return r;
  }

 private:
  boost::asio::awaitable<void> page(std::size_t i, std::uint16_t port) {
    namespace asio = boost::asio;
    namespace beast = boost::beast;
    beast::websocket::stream<beast::tcp_stream> ws(co_await asio::this_coro::executor);
    co_await beast::get_lowest_layer(ws).async_connect(
        asio::ip::tcp::endpoint(asio::ip::address_v4::loopback(), port), asio::use_awaitable);
    beast::get_lowest_layer(ws).socket().set_option(asio::ip::tcp::no_delay(true));
    co_await ws.async_handshake("127.0.0.1", "/api", asio::use_awaitable);
    ws.binary(true);
    co_await ws.async_write(asio::buffer(hello_), asio::use_awaitable);
    co_await ws.async_write(asio::buffer(subscribe_), asio::use_awaitable);
    ++subscribed_;
    Conn& c = conns_[i];
    beast::flat_buffer buffer;
    while (true) {
      co_await ws.async_read(buffer, asio::use_awaitable);
      const std::uint64_t now = unix_ns();
      const auto* p = static_cast<const unsigned char*>(buffer.cdata().data());
      const TelemetryStamp s = telemetry_stamp(p, p + buffer.size());
      buffer.consume(buffer.size());
      if (!s.ok) continue;
      if (now >= t1_) break;
      if (now >= t0_) {
        ++c.received;
        if (c.last_seq != 0) {
          if (s.seq > c.last_seq + 1) c.gaps += s.seq - c.last_seq - 1;
          if (s.seq <= c.last_seq) ++c.dups;
        }
        lat_ms_.push_back(static_cast<float>(static_cast<double>(now - s.sent_unix_ns) * 1e-6));
      }
      c.last_seq = s.seq;
    }
  }

  std::size_t pages_;
  unsigned rate_hz_;
  double window_s_;
  std::string hello_, subscribe_;
  std::vector<Conn> conns_;  // only the counters: the io thread owns the sockets
  std::vector<float> lat_ms_;
  boost::asio::io_context ioc_{1};
  std::thread thread_;
  std::atomic<std::uint64_t> t0_{~std::uint64_t{0}};
  std::atomic<std::uint64_t> t1_{~std::uint64_t{0}};
  std::atomic<std::size_t> subscribed_{0};
  std::atomic<std::size_t> failed_{0};
  std::atomic<std::size_t> finished_{0};
};

/// Keeps the twin busy: JointMoves of the base back and forth, queued until the queue is full.
void top_up_jobs(Client& c) {
  const v1::Limits& l = c.welcome().limits();
  for (int i = 0; i < 32; ++i) {
    v1::JobSpec spec;
    for (int j = 0; j < l.joints_size(); ++j) {
      const v1::JointLimit& jl = l.joints(j);
      double d = jl.home_servo_deg();
      if (j == 0)
        d = std::clamp(jl.home_servo_deg() + (i % 2 ? 40.0 : -40.0), jl.min_servo_deg(),
                       jl.max_servo_deg());
      spec.mutable_joint_move()->add_servo_deg(d);
    }
    spec.mutable_joint_move()->set_speed_fraction(0.3);
    spec.set_label("fanout-bench load");
    const v1::SubmitJobReply r = c.submit(spec);
    if (r.state() == v1::JOB_STATE_REJECTED) break;
  }
}

}  // namespace

int main(int argc, char** argv) {
  std::string gateway_exe = braccio::build_paths::gateway().string();
  std::string config = (braccio::build_paths::config_dir() / "twin.yaml").string();
  std::string mosquitto_exe = "/usr/sbin/mosquitto";
  std::vector<std::size_t> ns = {250, 500, 1000, 1500, 2000, 2500};
  double window_s = 4.0;
  double warmup_s = 1.5;
  bool idle = false;
  bool mqtt = true;
  CLI::App app{"telemetry fan-out at 50 Hz, against mosquitto"};
  app.add_option("--ns", ns, "client counts, N,N,...")->delimiter(',');
  app.add_option("--seconds", window_s, "measuring window per N");
  app.add_flag("--idle", idle, "no job running on the twin");
  bool no_mqtt = false;
  app.add_flag("--no-mqtt", no_mqtt, "skip the mosquitto peer");
  app.add_option("--gateway", gateway_exe, "braccio-gateway executable");
  app.add_option("--config", config, "gateway config");
  app.add_option("--mosquitto", mosquitto_exe, "mosquitto executable");
  std::size_t ws_pages = 200;
  unsigned ws_rate_hz = 20;
  app.add_option("--ws-pages", ws_pages,
                 "WebSocket pages beside the gateway's TCP clients (0: none)");
  app.add_option("--ws-rate", ws_rate_hz, "the pages' telemetry rate, Hz")
      ->check(CLI::Range(1, 100));
  CLI11_PARSE(app, argc, argv);
  mqtt = !no_mqtt;

  try {
    const rlim_t nofile = raise_nofile_limit();
    const int ncpu = cpu_count();
    const int server_cpu = ncpu >= 2 ? 1 : -1;
    const int client_cpu = ncpu >= 2 ? 0 : -1;
    pin_to_cpu(client_cpu);
    std::printf(
        "braccio-fanout-bench: telemetry at %d Hz, window %.1f s after %.1f s warm-up; servers on "
        "CPU %d, "
        "clients on CPU %d (one epoll thread); RLIMIT_NOFILE %llu; twin %s\n",
        kRateHz, window_s, warmup_s, server_cpu, client_cpu,
        static_cast<unsigned long long>(nofile),
        idle ? "idle" : "running JointMoves (realtime pacing)");
    std::printf("gateway: %s --config %s\n", gateway_exe.c_str(), config.c_str());

    GatewayWithWeb gw(gateway_exe, config, server_cpu, ws_pages > 0);
    if (ws_pages > 0)
      std::printf("web port %u: %zu WebSocket pages at %u Hz beside the TCP clients (gw-ws)\n",
                  gw.web_port(), ws_pages, ws_rate_hz);
    auto control = Client::connect("127.0.0.1", gw.port(), "fanout-bench-control");
    control->subscribe(kRateHz);
    auto sample_t = control->next_telemetry(std::chrono::seconds(5));
    if (!sample_t) throw std::runtime_error("no telemetry from the gateway");
    control->unsubscribe();
    v1::ServerMessage sample;
    *sample.mutable_telemetry() = *sample_t;
    std::printf("telemetry frame: %zu bytes (ServerMessage body)\n", sample.ByteSizeLong());

    std::unique_ptr<ChildProcess> broker;
    std::unique_ptr<Publisher> publisher;
    std::uint16_t mqtt_port = 0;
    std::string mqtt_conf;
    if (mqtt) {
      mqtt_port = free_port();
      mqtt_conf = "/tmp/braccio-fanout-mosquitto-" + std::to_string(getpid()) + ".conf";
      std::ofstream(mqtt_conf) << "listener " << mqtt_port << " 127.0.0.1\nallow_anonymous true\n"
                               << "persistence false\nset_tcp_nodelay true\nmax_connections -1\n"
                               << "log_dest stderr\nlog_type error\n";
      broker = std::make_unique<ChildProcess>(
          std::vector<std::string>{mosquitto_exe, "-c", mqtt_conf}, server_cpu);
      int probe = -1;
      for (int i = 0; i < 100 && probe < 0; ++i) {
        probe = connect_loopback(mqtt_port);
        if (probe < 0) std::this_thread::sleep_for(std::chrono::milliseconds(20));
      }
      if (probe < 0) throw std::runtime_error("mosquitto did not start (" + mosquitto_exe + ")");
      close(probe);
      publisher = std::make_unique<Publisher>(mqtt_port, sample, client_cpu);
      std::printf("mosquitto: %s -c %s (port %u), publisher on CPU %d\n", mosquitto_exe.c_str(),
                  mqtt_conf.c_str(), mqtt_port, client_cpu);
      kill(broker->pid(), SIGSTOP);
    }
    std::printf("\n");

    std::map<std::size_t, std::pair<Result, Result>> results;
    for (std::size_t n : ns) {
      if (!idle) top_up_jobs(*control);
      std::unique_ptr<WsPages> pages;
      if (ws_pages > 0)
        pages = std::make_unique<WsPages>(gw.web_port(), ws_pages, ws_rate_hz, warmup_s, window_s,
                                          client_cpu);
      Result g = run_clients(Protocol::kGateway, gw.port(), n, warmup_s, window_s);
      print_row("gateway", g);
      if (pages) {
        print_row("gw-ws", pages->result());
        pages.reset();
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(1500));  // let it close the sessions
      Result m;
      if (mqtt) {
        kill(gw.pid(), SIGSTOP);
        kill(broker->pid(), SIGCONT);
        publisher->set_active(true);
        m = run_clients(Protocol::kMqtt, mqtt_port, n, warmup_s, window_s);
        publisher->set_active(false);
        print_row("mosquitto", m);
        std::this_thread::sleep_for(std::chrono::milliseconds(1500));
        kill(broker->pid(), SIGSTOP);
        kill(gw.pid(), SIGCONT);
      }
      results[n] = {g, m};
    }

    std::size_t best_g = 0, best_m = 0;
    for (const auto& [n, r] : results) {
      if (r.first.ok()) best_g = std::max(best_g, n);
      if (r.second.ok()) best_m = std::max(best_m, n);
    }
    std::printf("\nlargest N with nothing missed and p99 < 20 ms:  gateway %zu", best_g);
    if (mqtt) std::printf("   mosquitto %zu", best_m);
    std::printf("   (goal: gateway >= 1500)\n");

    if (broker) {
      kill(broker->pid(), SIGCONT);
      publisher.reset();
      broker->stop();
      std::remove(mqtt_conf.c_str());
    }
    control.reset();
    gw.stop();
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "braccio-fanout-bench: %s\n", e.what());
    return 1;
  }
}
