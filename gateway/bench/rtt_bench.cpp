// braccio-rtt-bench: request round trip on loopback against a real braccio-gateway process,
// and in the same run its floor: a raw TCP echo server (a thread of this process) that reads
// each request frame and answers with the bytes of the gateway's own response, so that both
// move the same bytes through the same client loop (encode, write, read one frame, parse).
//
//   braccio-rtt-bench [--requests 20000] [--warmup 2000] [--gateway EXE] [--config FILE]
//
// The servers (the gateway process, the echo thread) run on CPU 1, the client on CPU 0.
// Requests are sequential: one in flight. Each kind runs in alternating rounds (gateway, echo,
// gateway, echo, ...) so that drift in the machine hits both alike.

#include <cinttypes>
#include <functional>

#include <CLI/CLI.hpp>

#include "bench_support.hpp"
#include "braccio/api.hpp"
#include "braccio/api/wire_frame.hpp"
#include "braccio/client/client.hpp"

using namespace braccio;
using namespace braccio::bench;

namespace {

constexpr int kRounds = 4;

/// One blocking connection speaking frames.
class FrameConn {
 public:
  explicit FrameConn(std::uint16_t port) : fd_(connect_loopback(port)), decoder_(64u << 20) {
    if (fd_ < 0) fail("connect");
  }
  ~FrameConn() { close(fd_); }
  void send(const std::string& frame) { write_all(fd_, frame); }
  /// The next whole frame's body.
  const std::string& receive() {
    while (true) {
      std::string_view data(pending_.data() + off_, pending_.size() - off_);
      const auto before = data.size();
      const auto st = decoder_.next(data);
      off_ += before - data.size();
      if (off_ == pending_.size()) pending_.clear(), off_ = 0;
      if (st == gateway::WireFrameDecoder::Status::kFrame) return decoder_.body();
      if (st != gateway::WireFrameDecoder::Status::kNeedMore) fail("bad frame from the server");
      char buf[65536];
      const ssize_t n = ::read(fd_, buf, sizeof buf);
      if (n <= 0) fail("read");
      pending_.append(buf, static_cast<std::size_t>(n));
    }
  }

 private:
  int fd_;
  gateway::WireFrameDecoder decoder_;
  std::string pending_;
  std::size_t off_ = 0;
};

/// The floor: reads a varint-prefixed frame, answers with `reply` (fixed bytes), repeat.
class EchoServer {
 public:
  EchoServer(int cpu) {
    listen_fd_ = listen_loopback(port_);
    thread_ = std::thread([this, cpu] {
      pin_to_cpu(cpu);
      run();
    });
  }
  ~EchoServer() {
    shutdown(listen_fd_, SHUT_RDWR);
    close(listen_fd_);
    thread_.join();
  }
  std::uint16_t port() const { return port_; }
  /// The bytes to answer with (set before the client sends).
  void set_reply(std::string reply) {
    std::lock_guard lock(mutex_);
    reply_ = std::move(reply);
  }

 private:
  void run() {
    while (true) {
      const int fd = accept(listen_fd_, nullptr, nullptr);
      if (fd < 0) return;
      const int one = 1;
      setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
      std::string reply;
      {
        std::lock_guard lock(mutex_);
        reply = reply_;
      }
      std::vector<unsigned char> buf(65536);
      std::size_t used = 0;
      while (true) {
        const ssize_t n = ::read(fd, buf.data() + used, buf.size() - used);
        if (n <= 0) break;
        used += static_cast<std::size_t>(n);
        // Answer each whole frame.
        const unsigned char* p = buf.data();
        const unsigned char* end = p + used;
        while (true) {
          const unsigned char* q = p;
          std::uint64_t len = 0;
          if (!read_varint(q, end, len) || static_cast<std::uint64_t>(end - q) < len) break;
          p = q + len;
          write_all(fd, reply);
        }
        used = static_cast<std::size_t>(end - p);
        if (used) std::memmove(buf.data(), p, used);
      }
      close(fd);
    }
  }
  int listen_fd_ = -1;
  std::uint16_t port_ = 0;
  std::mutex mutex_;
  std::string reply_;
  std::thread thread_;
};

struct Stats {
  double p50 = 0, p99 = 0, p999 = 0, mean = 0, max = 0;
  std::size_t n = 0;
};

Stats stats_of(std::vector<double> us) {
  Stats s;
  s.n = us.size();
  double sum = 0;
  for (double v : us) sum += v;
  s.mean = us.empty() ? 0 : sum / static_cast<double>(us.size());
  s.p50 = percentile(us, 50);
  s.p99 = percentile(us, 99);
  s.p999 = percentile(us, 99.9);
  s.max = us.empty() ? 0 : us.back();
  return s;
}

/// Runs `count` sequential requests built by `make` on `conn`, appending round trips (us).
void run_requests(FrameConn& conn, std::uint64_t& request_id, std::size_t count,
                  const std::function<void(v1::ClientMessage&)>& make, bool check_id,
                  std::vector<double>* out) {
  v1::ClientMessage m;
  v1::ServerMessage r;
  std::string frame;
  for (std::size_t i = 0; i < count; ++i) {
    const std::uint64_t t0 = mono_ns();
    m.Clear();
    m.set_request_id(++request_id);
    make(m);
    frame.clear();
    gateway::append_wire_frame(m, frame);
    conn.send(frame);
    while (true) {
      const std::string& body = conn.receive();
      if (!r.ParseFromString(body)) fail("unparseable response");
      if (!check_id || r.request_id() == m.request_id()) break;  // skip pushed messages
    }
    const std::uint64_t t1 = mono_ns();
    if (out) out->push_back(static_cast<double>(t1 - t0) * 1e-3);
  }
}

}  // namespace

int main(int argc, char** argv) {
  std::string gateway_exe = BRACCIO_GATEWAY_EXE;
  std::string config = BRACCIO_BENCH_MAX_CONFIG;
  std::size_t requests = 20000;
  std::size_t warmup = 2000;
  CLI::App app{"request round trip against a raw TCP echo of the same bytes"};
  app.add_option("--requests", requests, "sequential requests per kind");
  app.add_option("--warmup", warmup, "requests before measuring");
  app.add_option("--gateway", gateway_exe, "braccio-gateway executable");
  app.add_option("--config", config, "gateway config");
  CLI11_PARSE(app, argc, argv);

  try {
    const int ncpu = cpu_count();
    const int server_cpu = ncpu >= 2 ? 1 : -1;
    const int client_cpu = ncpu >= 2 ? 0 : -1;
    pin_to_cpu(client_cpu);
    GatewayChild gw(gateway_exe, config, server_cpu);
    EchoServer echo(server_cpu);
    std::printf(
        "braccio-rtt-bench: %zu sequential requests per kind after %zu warm-up, in %d alternating "
        "rounds; "
        "servers on CPU %d, client on CPU %d\n",
        requests, warmup, kRounds, server_cpu, client_cpu);
    std::printf("gateway: %s --config %s (port %u); echo: a blocking thread in this process\n\n",
                gateway_exe.c_str(), config.c_str(), gw.port());

    // A finished job to ask about, submitted from another connection (its events go there).
    std::uint64_t job_id = 0;
    {
      auto c = Client::connect("127.0.0.1", gw.port(), "rtt-bench-setup");
      v1::JobSpec spec;
      spec.mutable_home()->set_speed_fraction(1.0);
      spec.set_label("rtt-bench");
      job_id = c->submit(spec).job_id();
      c->wait_job(job_id, std::chrono::seconds(20));
    }

    struct Kind {
      const char* name;
      std::function<void(v1::ClientMessage&)> make;
    };
    const std::vector<Kind> kinds = {
        {"Ping", [](v1::ClientMessage& m) { m.mutable_ping()->set_client_time_ns(unix_ns()); }},
        {"GetJob", [job_id](v1::ClientMessage& m) { m.mutable_get_job()->set_job_id(job_id); }},
        {"ListJobs",
         [](v1::ClientMessage& m) {
           m.mutable_list_jobs()->set_include_finished(true);
           m.mutable_list_jobs()->set_max_jobs(10);
         }},
    };

    FrameConn g(gw.port());
    std::uint64_t gid = 0;
    {
      v1::ClientMessage h;
      h.set_request_id(++gid);
      h.mutable_hello()->set_client_name("rtt-bench");
      h.mutable_hello()->set_protocol_version(1);
      g.send(gateway::encode_wire_frame(h));
      v1::ServerMessage w;
      w.ParseFromString(g.receive());
      if (!w.has_welcome()) throw std::runtime_error("no Welcome from the gateway");
    }

    std::printf("%-9s %-8s %7s %7s %9s %9s %9s %9s %9s\n", "request", "server", "req B", "resp B",
                "p50 us", "p99 us", "p99.9 us", "mean us", "max us");
    bool goal_ok = true;
    for (const Kind& k : kinds) {
      // The gateway's real response, for its size and for the echo to send back.
      v1::ClientMessage m;
      m.set_request_id(gid + 1);
      k.make(m);
      const std::string req = gateway::encode_wire_frame(m);
      g.send(req);
      ++gid;
      const std::string resp_body = g.receive();
      const std::string resp =
          gateway::encode_length(static_cast<std::uint32_t>(resp_body.size())) + resp_body;
      echo.set_reply(resp);
      FrameConn e(echo.port());
      std::uint64_t eid = 0;

      run_requests(g, gid, warmup, k.make, true, nullptr);
      run_requests(e, eid, warmup, k.make, false, nullptr);
      std::vector<double> gu, eu;
      gu.reserve(requests);
      eu.reserve(requests);
      for (int round = 0; round < kRounds; ++round) {
        run_requests(g, gid, requests / kRounds, k.make, true, &gu);
        run_requests(e, eid, requests / kRounds, k.make, false, &eu);
      }
      const Stats gs = stats_of(gu);
      const Stats es = stats_of(eu);
      std::printf("%-9s %-8s %7zu %7zu %9.1f %9.1f %9.1f %9.1f %9.1f\n", k.name, "gateway",
                  req.size(), resp.size(), gs.p50, gs.p99, gs.p999, gs.mean, gs.max);
      std::printf("%-9s %-8s %7zu %7zu %9.1f %9.1f %9.1f %9.1f %9.1f\n", k.name, "echo", req.size(),
                  resp.size(), es.p50, es.p99, es.p999, es.mean, es.max);
      std::printf("%-9s %-8s %7s %7s %9.2f %9.2f %9.2f %9.2f\n", k.name, "ratio", "", "",
                  gs.p50 / es.p50, gs.p99 / es.p99, gs.p999 / es.p999, gs.mean / es.mean);
      const bool ok = gs.p99 <= 79.0 && gs.p99 <= 1.5 * es.p99;
      goal_ok = goal_ok && ok;
      std::printf("%-9s goal (p99 <= gRPC's 79 us and <= 1.5 x echo's p99 %.1f us): %s\n\n", k.name,
                  1.5 * es.p99, ok ? "met" : "NOT met");
    }
    std::printf("round-trip goal: %s\n", goal_ok ? "met" : "NOT met");
    gw.stop();
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "braccio-rtt-bench: %s\n", e.what());
    return 1;
  }
}
