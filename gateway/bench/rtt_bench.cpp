// braccio-rtt-bench: request round trip on loopback against a real braccio-gateway process,
// and in the same run its floor: a raw TCP echo server (a thread of this process) that reads
// each request frame and answers with the bytes of the gateway's own response, so that both
// move the same bytes through the same client loop (encode, write, read one frame, parse).
//
//   braccio-rtt-bench [--requests 20000] [--warmup 2000] [--gateway EXE] [--config FILE]
//                     [--tls-requests 4000] [--submits 400] [--connects 200] [--no-echo]
//
// The servers (the gateway process, the echo thread) run on CPU 1, the client on CPU 0.
// Requests are sequential: one in flight. Each kind runs in alternating rounds (gateway, echo,
// gateway, echo, ...) so that drift in the machine hits both alike.
//
// Then TLS beside plain TCP: a second gateway on the same config with listen.tls (a CA and a
// certificate for 127.0.0.1 made with the openssl command line), both driven through
// braccio::Client (the library users have): Ping and a SubmitJob's reply (a short move, cancelled
// untimed after each) in alternating rounds, and the connect time (TCP, TLS handshake, Hello to
// Welcome), with the ratio TLS / plain of each figure.

#include <cinttypes>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>

#include <CLI/CLI.hpp>

#include "bench_support.hpp"
#include "braccio/api.hpp"
#include "braccio/api/wire_frame.hpp"
#include "braccio/client/client.hpp"
#include "braccio/common/build_paths.hpp"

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

// A CA and a server certificate for 127.0.0.1 in a temporary directory, and a copy of the
// gateway's config with listen.tls pointing at them (removed at exit).
class TlsSetup {
 public:
  explicit TlsSetup(const std::string& config) {
    dir_ = std::filesystem::temp_directory_path() / ("braccio-rtt-tls-" + std::to_string(getpid()));
    std::filesystem::create_directories(dir_);
    const std::string ec = " -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes ";
    const std::string script =
        "cd '" + dir_.string() + "' && openssl req -x509" + ec +
        "-keyout ca.key -out ca.pem -days 2 -subj /CN=rtt-bench-ca && openssl req" + ec +
        "-keyout server.key -out server.csr -subj /CN=127.0.0.1 && printf "
        "'subjectAltName=IP:127.0.0.1\\n' > san.ext && openssl x509 -req -in server.csr -CA "
        "ca.pem -CAkey ca.key -CAcreateserial -out server.pem -days 2 -extfile san.ext";
    if (std::system(("(" + script + ") > /dev/null 2>&1").c_str()) != 0)
      throw std::runtime_error("openssl could not make the bench's certificates in " +
                               dir_.string());
    // The config's own text, its relative paths made absolute, with listen.tls added.
    const std::filesystem::path base = std::filesystem::absolute(config).parent_path();
    std::ifstream in(config);
    std::ofstream out(dir_ / "tls.yaml");
    bool in_listen = false;
    for (std::string line; std::getline(in, line);) {
      for (const char* key : {"urdf: ", "scene: "}) {
        const auto at = line.find(key);
        if (at != std::string::npos && line.find(": /", at) == std::string::npos) {
          const std::size_t value = at + std::string(key).size();
          const std::size_t end = line.find_first_of(" #", value);
          const std::string rel = line.substr(value, end - value);
          line = line.substr(0, value) + (base / rel).lexically_normal().string() +
                 (end == std::string::npos ? "" : line.substr(end));
        }
      }
      out << line << "\n";
      if (line.rfind("listen:", 0) == 0) {
        in_listen = true;
        out << "  tls: {cert: " << (dir_ / "server.pem").string()
            << ", key: " << (dir_ / "server.key").string() << "}\n";
      }
    }
    if (!in_listen)
      throw std::runtime_error(config + " has no listen: section to add listen.tls to");
  }
  ~TlsSetup() {
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);
  }
  std::string config() const { return (dir_ / "tls.yaml").string(); }
  std::string ca() const { return (dir_ / "ca.pem").string(); }

 private:
  std::filesystem::path dir_;
};

double us_since(std::uint64_t t0) { return static_cast<double>(mono_ns() - t0) * 1e-3; }

void print_pair(const char* what, const Stats& plain, const Stats& tls) {
  std::printf("%-13s %-6s %9.1f %9.1f %9.1f %9.1f %9.1f\n", what, "plain", plain.p50, plain.p99,
              plain.p999, plain.mean, plain.max);
  std::printf("%-13s %-6s %9.1f %9.1f %9.1f %9.1f %9.1f\n", what, "TLS", tls.p50, tls.p99, tls.p999,
              tls.mean, tls.max);
  std::printf("%-13s %-6s %9.2f %9.2f %9.2f %9.2f\n\n", what, "ratio", tls.p50 / plain.p50,
              tls.p99 / plain.p99, tls.p999 / plain.p999, tls.mean / plain.mean);
}

/// Plain TCP and TLS side by side, through braccio::Client.
void tls_beside_plain(const std::string& gateway_exe, const std::string& config, int server_cpu,
                      std::size_t requests, std::size_t submits, std::size_t connects) {
  TlsSetup setup(config);
  GatewayChild plain_gw(gateway_exe, config, server_cpu);
  GatewayChild tls_gw(gateway_exe, setup.config(), server_cpu);
  Client::Options plain;
  plain.host = "127.0.0.1";
  plain.port = plain_gw.port();
  plain.client_name = "rtt-bench";
  Client::Options tls = plain;
  tls.port = tls_gw.port();
  tls.tls = true;
  tls.ca_file = setup.ca();
  std::printf(
      "TLS beside plain TCP, through braccio::Client: gateways on ports %u (plain) and %u "
      "(listen.tls, ECDSA P-256 certificate); %zu Pings, %zu SubmitJob replies and %zu connects "
      "each, in %d alternating rounds\n",
      plain_gw.port(), tls_gw.port(), requests, submits, connects, kRounds);
  std::printf("%-13s %-6s %9s %9s %9s %9s %9s\n", "measure", "port", "p50 us", "p99 us", "p99.9 us",
              "mean us", "max us");
  auto pc = Client::connect(plain);
  auto tc = Client::connect(tls);
  v1::JobSpec spec;  // a short move: the reply waits for its plan
  for (double d : {90.0, 95.0, 90.0, 90.0, 90.0, 73.0}) spec.mutable_joint_move()->add_servo_deg(d);
  spec.mutable_joint_move()->set_speed_fraction(1.0);
  spec.set_label("rtt-bench");

  const auto pings = [](Client& c, std::size_t n, std::vector<double>* out) {
    for (std::size_t i = 0; i < n; ++i) {
      const std::uint64_t t0 = mono_ns();
      c.ping();
      if (out) out->push_back(us_since(t0));
    }
  };
  const auto submit_replies = [&spec](Client& c, std::size_t n, std::vector<double>* out) {
    for (std::size_t i = 0; i < n; ++i) {
      const std::uint64_t t0 = mono_ns();
      const v1::SubmitJobReply r = c.submit(spec);
      if (out) out->push_back(us_since(t0));
      if (r.state() == v1::JOB_STATE_REJECTED)
        throw std::runtime_error("SubmitJob refused: " + r.error().message());
      // Untimed: the next one finds the queue empty (at full speed it may have ended already).
      try {
        if (!is_final(c.cancel(r.job_id()).state()))
          c.wait_job(r.job_id(), std::chrono::seconds(10));
      } catch (const ClientError& e) {
        if (e.code() != v1::JOB_FINISHED) throw;
      }
    }
  };
  const auto connect_times = [](const Client::Options& o, std::size_t n, std::vector<double>* out) {
    for (std::size_t i = 0; i < n; ++i) {
      const std::uint64_t t0 = mono_ns();
      auto c = Client::connect(o);
      if (out) out->push_back(us_since(t0));
    }
  };

  pings(*pc, requests / 10, nullptr);
  pings(*tc, requests / 10, nullptr);
  std::vector<double> pp, tp, ps, ts, pconn, tconn;
  for (int round = 0; round < kRounds; ++round) {
    pings(*pc, requests / kRounds, &pp);
    pings(*tc, requests / kRounds, &tp);
  }
  print_pair("Ping", stats_of(pp), stats_of(tp));
  submit_replies(*pc, submits / 10, nullptr);
  submit_replies(*tc, submits / 10, nullptr);
  for (int round = 0; round < kRounds; ++round) {
    submit_replies(*pc, submits / kRounds, &ps);
    submit_replies(*tc, submits / kRounds, &ts);
  }
  print_pair("SubmitJob", stats_of(ps), stats_of(ts));
  connect_times(plain, connects / 10, nullptr);
  connect_times(tls, connects / 10, nullptr);
  for (int round = 0; round < kRounds; ++round) {
    connect_times(plain, connects / kRounds, &pconn);
    connect_times(tls, connects / kRounds, &tconn);
  }
  const Stats pcs = stats_of(pconn);
  const Stats tcs = stats_of(tconn);
  print_pair("connect+Hello", pcs, tcs);
  std::printf("TLS handshake (connect+Hello, TLS minus plain): p50 %.1f us, mean %.1f us\n\n",
              tcs.p50 - pcs.p50, tcs.mean - pcs.mean);
  pc.reset();
  tc.reset();
  tls_gw.stop();
  plain_gw.stop();
}

}  // namespace

int main(int argc, char** argv) {
  std::string gateway_exe = braccio::build_paths::gateway().string();
  std::string config = (braccio::build_paths::config_dir() / "twin-max.yaml").string();
  std::size_t requests = 20000;
  std::size_t warmup = 2000;
  CLI::App app{"request round trip against a raw TCP echo of the same bytes"};
  app.add_option("--requests", requests, "sequential requests per kind");
  app.add_option("--warmup", warmup, "requests before measuring");
  app.add_option("--gateway", gateway_exe, "braccio-gateway executable");
  app.add_option("--config", config, "gateway config");
  std::size_t tls_requests = 4000, submits = 400, connects = 200;
  bool no_echo = false;
  app.add_option("--tls-requests", tls_requests, "Pings per port in the TLS comparison");
  app.add_option("--submits", submits, "SubmitJob replies per port in the TLS comparison");
  app.add_option("--connects", connects, "connects per port in the TLS comparison");
  app.add_flag("--no-echo", no_echo, "only the TLS comparison");
  CLI11_PARSE(app, argc, argv);

  try {
    const int ncpu = cpu_count();
    const int server_cpu = ncpu >= 2 ? 1 : -1;
    const int client_cpu = ncpu >= 2 ? 0 : -1;
    pin_to_cpu(client_cpu);
    if (no_echo) {
      tls_beside_plain(gateway_exe, config, server_cpu, tls_requests, submits, connects);
      return 0;
    }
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
    std::printf("round-trip goal: %s\n\n", goal_ok ? "met" : "NOT met");
    gw.stop();
    tls_beside_plain(gateway_exe, config, server_cpu, tls_requests, submits, connects);
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "braccio-rtt-bench: %s\n", e.what());
    return 1;
  }
}
