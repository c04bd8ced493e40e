#include "braccio/server/server.hpp"

#include <spdlog/spdlog.h>

#include <chrono>

#include "braccio/api/error.hpp"
#include "braccio/jobs/sqlite_job_store.hpp"
#include "braccio/server/tcp_session.hpp"
#include "braccio/server/telemetry.hpp"
#include "braccio/server/web_session.hpp"

namespace braccio::gateway {

namespace asio = boost::asio;
using asio::ip::tcp;

Planner::Options planner_options(const LimitsConfig& limits, double servo_frame_s) {
  Planner::Options o;
  o.servo_frame_s = servo_frame_s;
  o.accel_deg_s2 = limits.accel_deg_s2;
  o.default_speed_fraction = limits.default_speed_fraction;
  o.max_waypoints = limits.max_trajectory_waypoints;
  o.max_samples = limits.max_trajectory_samples;
  o.max_job_duration_s = limits.max_job_duration_s;
  return o;
}

namespace {

/// The journal under config.journal.state_dir (made if missing), or the jobs in memory.
std::unique_ptr<JobStore> make_job_store(const Config& config) {
  const JournalConfig& j = config.journal;
  if (j.state_dir.empty()) {
    spdlog::info("jobs kept in memory, lost at exit (no journal: in the config)");
    return std::make_unique<InMemoryJobStore>(config.limits.job_history,
                                              config.limits.job_history_bytes);
  }
  std::error_code ec;
  std::filesystem::create_directories(j.state_dir, ec);
  if (ec) {
    throw std::runtime_error("journal.state_dir " + j.state_dir.string() +
                             ": cannot make the directory: " + ec.message());
  }
  SqliteJobStore::Options options;
  options.synchronous = j.synchronous == "normal" ? SqliteJobStore::Synchronous::kNormal
                                                  : SqliteJobStore::Synchronous::kFull;
  options.keep_jobs = j.keep_jobs;
  auto store = std::make_unique<SqliteJobStore>(j.file(), options);
  spdlog::info("jobs kept in the {}", store->description());
  return store;
}

}  // namespace

Server::Server(asio::io_context& io, const Config& config, const model::ArmModel& model,
               Backend& backend)
    : io_(io),
      config_(config),
      budget_(MemoryBudget::make(config.limits.max_total_pending_bytes)),
      backend_(backend),
      planner_(model, planner_options(config.limits, backend.servo_frame_s())),
      store_(make_job_store(config)),
      engine_(
          planner_, backend, *store_,
          JobEngine::Options{.max_queue_depth = config.limits.max_queue_depth,
                             .max_planning_s = config.limits.max_planning_s,
                             .min_free_bytes = config.journal.state_dir.empty()
                                                   ? 0
                                                   : config.journal.min_free_bytes,
                             .place_tolerance_m = config.limits.place_tolerance_mm * 1e-3},
          [this](const v1::Job& job, std::uint64_t owner) {
            // After the request that caused it has been answered.
            asio::post(io_, [this, job, owner, alive = std::weak_ptr<bool>(alive_)] {
              if (!alive.lock()) return;
              state_dirty_ = true;  // the telemetry's job fields changed
              count_job(job);
              hub_.broadcast_job(job, owner);
            });
          },
          [this](std::function<void()> f) { asio::post(io_, std::move(f)); }),
      poses_(*store_),
      hub_(io, [this](std::uint64_t seq) { return telemetry_frame(seq); }),
      dispatcher_(
          io, config_, engine_, poses_, hub_,
          make_welcome(model, backend, planner_.limits(), config.limits, config.faults.injection),
          [this] { state_dirty_ = true; }, &backend),
      acceptor_(io),
      web_acceptor_(io) {
  const auto bind = [](tcp::acceptor& acceptor, const std::string& address_text, std::uint16_t port,
                       const std::string& keys) {
    const std::string where = "listen on " + address_text + " port " + std::to_string(port);
    boost::system::error_code ec;
    const asio::ip::address address = asio::ip::make_address(address_text, ec);
    if (ec) throw std::runtime_error("cannot " + where + ": not an IP address");
    const tcp::endpoint ep(address, port);
    if (acceptor.open(ep.protocol(), ec) ||
        acceptor.set_option(tcp::acceptor::reuse_address(true), ec) || acceptor.bind(ep, ec) ||
        acceptor.listen(asio::socket_base::max_listen_connections, ec)) {
      throw std::runtime_error("cannot " + where + " (" + keys + "): " + ec.message());
    }
  };
  // An open gateway (no tokens) lets anyone who reaches it move the arm: the loopback only.
  const auto refuse_open = [&](const std::string& address_text, const std::string& key) {
    boost::system::error_code ec;
    const asio::ip::address address = asio::ip::make_address(address_text, ec);
    if (config.tokens.empty() && !ec && !address.is_loopback())
      throw std::runtime_error(
          key + " is " + address_text +
          ", not a loopback address, and auth.tokens is empty: anyone who can reach it could "
          "move the arm. Give auth.tokens ({name, role, sha256}; braccio-gateway --hash-token "
          "prints a token's sha256) or listen on 127.0.0.1");
  };
  was_estopped_ = engine_.estopped();  // one restored from the journal is not a new one
  refuse_open(config.listen_address, "listen.address");
  if (drives_real_arm(config) && config.tokens.empty())
    spdlog::warn(
        "auth.open: true and no token on a real arm ({}): every local user, process and web "
        "page that reaches 127.0.0.1 may move it. Give auth.tokens to close it",
        config.backend.mega.device);
  if (config.tls.enabled()) {
    namespace ssl = asio::ssl;
    tls_ = std::make_unique<ssl::context>(ssl::context::tls_server);
    tls_->set_options(ssl::context::default_workarounds | ssl::context::no_sslv2 |
                      ssl::context::no_sslv3 | ssl::context::no_tlsv1 | ssl::context::no_tlsv1_1);
    boost::system::error_code ec;
    if (tls_->use_certificate_chain_file(config.tls.cert.string(), ec))
      throw std::runtime_error("listen.tls.cert (" + config.tls.cert.string() +
                               "): cannot load a PEM certificate: " + ec.message());
    if (tls_->use_private_key_file(config.tls.key.string(), ssl::context::pem, ec))
      throw std::runtime_error("listen.tls.key (" + config.tls.key.string() +
                               "): cannot load a PEM private key: " + ec.message());
    if (SSL_CTX_check_private_key(tls_->native_handle()) != 1)
      throw std::runtime_error("listen.tls.key (" + config.tls.key.string() +
                               ") is not the key of listen.tls.cert (" + config.tls.cert.string() +
                               ")");
  }
  if (config.web.enabled) refuse_open(config.web.address, "web.address");
  bind(acceptor_, config.listen_address, config.port, "listen: in the config, or --port");
  if (config.web.enabled)
    bind(web_acceptor_, config.web.address, config.web.port, "web: in the config");
  state_ = backend_.latest();
  // Before any client: what the journal left unfinished ends now, and the arm stays put.
  if (const std::size_t ended = engine_.recover_after_restart(); ended > 0)
    spdlog::warn("{} job(s) left unfinished by the last run ended (GATEWAY_RESTARTED)", ended);
}

Server::~Server() { *alive_ = false; }

std::uint16_t Server::port() const { return acceptor_.local_endpoint().port(); }

std::uint16_t Server::web_port() const {
  return web_acceptor_.is_open() ? web_acceptor_.local_endpoint().port() : 0;
}

void Server::start() {
  asio::co_spawn(io_, accept_loop(acceptor_, [this](tcp::socket s) { serve_tcp(std::move(s)); }),
                 asio::detached);
  if (web_acceptor_.is_open()) {
    asio::co_spawn(io_,
                   accept_loop(web_acceptor_, [this](tcp::socket s) { serve_web(std::move(s)); }),
                   asio::detached);
  }
  std::weak_ptr<bool> alive = alive_;
  backend_.start([this, alive](const BackendState& s) {
    asio::post(io_, [this, alive, s] {
      if (alive.lock()) on_backend_state(s);
    });
  });
}

namespace {

TcpSession::Limits session_limits(const LimitsConfig& l) {
  return TcpSession::Limits{l.max_frame_bytes,     l.max_pending_events, l.max_pending_bytes,
                            l.slow_client_grace_s, l.hello_timeout_s,    l.frame_timeout_s,
                            l.unread_timeout_s};
}

}  // namespace

asio::awaitable<void> Server::accept_loop(tcp::acceptor& acceptor,
                                          std::function<void(tcp::socket)> serve) {
  asio::steady_timer backoff(io_);
  std::uint64_t failures = 0;
  auto last_log = std::chrono::steady_clock::time_point{};
  while (acceptor.is_open()) {
    boost::system::error_code ec;
    tcp::socket socket =
        co_await acceptor.async_accept(asio::redirect_error(asio::use_awaitable, ec));
    if (ec) {
      if (ec == asio::error::operation_aborted) co_return;
      // Out of descriptors (EMFILE) and the like: wait before trying again, and say so once a
      // second at most instead of spinning and flooding the log.
      ++failures;
      const auto now = std::chrono::steady_clock::now();
      if (now - last_log >= std::chrono::seconds(1)) {
        spdlog::warn("accept: {} ({} failures so far); retrying in 100 ms", ec.message(), failures);
        last_log = now;
      }
      backoff.expires_after(std::chrono::milliseconds(100));
      co_await backoff.async_wait(asio::redirect_error(asio::use_awaitable, ec));
      continue;
    }
    serve(std::move(socket));
  }
}

void Server::serve_tcp(tcp::socket socket) {
  auto session = std::make_shared<TcpSession>(std::move(socket), dispatcher_, next_session_id_++,
                                              session_limits(config_.limits), tls_.get(), budget_);
  spdlog::debug("session {} from {}", session->id(), session->address());
  session->start();
  admit(session);
}

void Server::serve_web(tcp::socket socket) {
  const std::uint32_t cap = config_.limits.max_connections;
  if (*http_sessions_ >= cap) {
    spdlog::warn("web connection refused: {} HTTP connections is the limit", cap);
    const std::string text = "the gateway serves at most " + std::to_string(cap) +
                             " HTTP connections (limits.max_connections): try again later\n";
    std::string response =
        "HTTP/1.1 503 Service Unavailable\r\nContent-Type: text/plain; charset=utf-8\r\n"
        "Connection: close\r\nContent-Length: " +
        std::to_string(text.size()) + "\r\n";
    for (const WebHeader& h : kWebSecurityHeaders)
      response.append(h.name).append(": ").append(h.value).append("\r\n");
    response += "\r\n" + text;
    boost::system::error_code ec;
    asio::write(socket, asio::buffer(response), ec);  // a few bytes into an empty socket buffer
    socket.shutdown(tcp::socket::shutdown_both, ec);
    return;
  }
  ++*http_sessions_;
  // Held by the session's upgrade callback: released when the session ends or is upgraded.
  std::shared_ptr<std::size_t> counted(http_sessions_.get(),
                                       [keep = http_sessions_](std::size_t* n) { --*n; });
  HttpSession::Options options;
  options.root = config_.web.root;
  options.arm_urdf = config_.arm.urdf;
  options.request_timeout_s = config_.limits.hello_timeout_s;
  options.access.port = web_port();
  options.access.address = config_.web.address;
  options.access.allowed_hosts = config_.web.allowed_hosts;
  options.access.allowed_origins = config_.web.allowed_origins;
  options.metrics = [this] { return metrics(); };
  options.tokens = config_.tokens;
  // https and wss with the TCP port's certificate when listen.tls is set.
  std::weak_ptr<bool> alive = alive_;
  auto http = std::make_shared<HttpSession>(
      tls_ ? WebStream::tls(std::move(socket), *tls_) : WebStream::plain(std::move(socket)),
      std::move(options),
      [this, alive, counted = std::move(counted)](WebStream upgraded, HttpRequest request) {
        if (!alive.lock() || shutting_down_) return;  // the connection is dropped
        auto peer =
            std::make_shared<WebSocketPeer>(std::move(upgraded), dispatcher_, next_session_id_++,
                                            session_limits(config_.limits), budget_);
        spdlog::debug("web session {} from {}", peer->id(), peer->address());
        peer->start(std::move(request));
        admit(peer);
      });
  http->start();
}

void Server::admit(const std::shared_ptr<Peer>& peer) {
  const LimitsConfig& l = config_.limits;
  hub_.add(peer);
  if (hub_.peer_count() > l.max_connections) {
    spdlog::warn("session {} from {} refused: {} connections is the limit", peer->id(),
                 peer->address(), l.max_connections);
    peer->goodbye(make_error(v1::OVERLOADED,
                             "the gateway serves at most " + std::to_string(l.max_connections) +
                                 " connections (limits.max_connections): try again later"));
  }
}

void Server::on_backend_state(const BackendState& s) {
  state_ = s;
  state_dirty_ = true;
  engine_.on_state(s);
  count_estop();
}

void Server::count_estop() {
  // Seen at each servo frame and at each scrape: an e-stop engaged since the last is counted.
  if (engine_.estopped() && !was_estopped_) ++estops_;
  was_estopped_ = engine_.estopped();
}

void Server::count_job(const v1::Job& job) {
  switch (job.state()) {
    case v1::JOB_STATE_QUEUED:
      ++jobs_submitted_;
      break;
    case v1::JOB_STATE_SUCCEEDED:
    case v1::JOB_STATE_FAILED:
    case v1::JOB_STATE_CANCELLED:
    case v1::JOB_STATE_INTERRUPTED:
      ++jobs_finished_[v1::JobState_Name(job.state()).substr(10)];  // after "JOB_STATE_"
      break;
    default:
      break;
  }
}

GatewayMetrics Server::metrics() {
  count_estop();
  GatewayMetrics m;
  m.jobs_finished = jobs_finished_;
  m.jobs_submitted = jobs_submitted_;
  m.estops = estops_;
  m.estop_engaged = engine_.estopped();
  m.queued_jobs = engine_.queued();
  m.clients = hub_.peer_count();
  m.http_connections = *http_sessions_;
  m.telemetry_frames = telemetry_frames_;
  m.backend_healthy = state_.healthy;
  m.backend_fault = state_.fault;
  m.link = state_.link;
  const JobEngine::JournalStatus journal = engine_.journal_status();
  m.journal_enabled = journal.space.has_value();
  m.journal_accepting = !m.journal_enabled || journal.accepting;
  m.journal_fault = journal.fault;
  if (journal.space) m.journal_free_bytes = journal.space->free_bytes;
  m.uptime_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - started_).count();
  return m;
}

WireFrame Server::telemetry_frame(std::uint64_t seq) {
  ++telemetry_frames_;
  if (state_dirty_) build_telemetry();
  v1::Telemetry* t = telemetry_msg_.mutable_telemetry();
  t->set_seq(seq);
  const std::uint64_t now = unix_time_ns();
  t->set_wall_time_s(static_cast<double>(now) * 1e-9);
  t->set_sent_unix_ns(now);
  return wire_frame_of(telemetry_msg_);
}

void Server::build_telemetry() {
  telemetry_msg_.Clear();
  v1::Telemetry* t = telemetry_msg_.mutable_telemetry();
  fill_telemetry(state_, *t);
  t->set_estop(engine_.estopped());
  if (const v1::Job* j = engine_.running()) {
    t->set_job_id(j->job_id());
    t->set_job_phase(j->phase());
    t->set_job_progress(j->progress());
  }
  t->set_queued_jobs(static_cast<std::uint32_t>(engine_.queued()));
  fill_journal_health(engine_, *t->mutable_journal());
  state_dirty_ = false;
}

void Server::shutdown(const std::string& reason) {
  if (shutting_down_) return;
  shutting_down_ = true;
  dispatcher_.set_shutting_down();
  spdlog::info("shutting down: {}", reason);
  boost::system::error_code ec;
  acceptor_.close(ec);
  web_acceptor_.close(ec);
  engine_.shutdown(reason);
  // Let the job events posted by the engine go out first, then the goodbyes.
  asio::co_spawn(
      io_,
      [this, reason]() -> asio::awaitable<void> {
        asio::steady_timer timer(io_);
        timer.expires_after(std::chrono::milliseconds(20));
        co_await timer.async_wait(asio::use_awaitable);
        hub_.stop();
        for (const auto& p : hub_.peers()) {
          p->goodbye(make_error(v1::SHUTTING_DOWN, "the gateway is shutting down: " + reason));
        }
        const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(1);
        while (hub_.peer_count() > 0 && std::chrono::steady_clock::now() < deadline) {
          timer.expires_after(std::chrono::milliseconds(10));
          co_await timer.async_wait(asio::use_awaitable);
        }
        for (const auto& p : hub_.peers()) p->close();
        backend_.stop();
        io_.stop();
      },
      asio::detached);
}

}  // namespace braccio::gateway
