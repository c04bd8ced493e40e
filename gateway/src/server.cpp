#include "braccio/gateway/server.hpp"

#include <spdlog/spdlog.h>

#include <array>
#include <chrono>
#include <deque>
#include <string_view>

#include "braccio/gateway/error.hpp"
#include "braccio/gateway/framing.hpp"
#include "braccio/model/servo_calibration.hpp"
#include "braccio/model/units.hpp"

namespace braccio::gateway {

namespace asio = boost::asio;
using asio::ip::tcp;

namespace {

std::uint64_t unix_ns() {
  return static_cast<std::uint64_t>(std::chrono::duration_cast<std::chrono::nanoseconds>(
                                        std::chrono::system_clock::now().time_since_epoch())
                                        .count());
}

std::shared_ptr<const std::string> frame_of(const v1::ServerMessage& m) {
  return std::make_shared<const std::string>(encode_frame(m));
}

void set_pose(v1::PoseMm* out, const Eigen::Isometry3d& X) {
  const Eigen::Vector3d p = X.translation() * 1e3;
  const Eigen::Quaterniond q(X.rotation());
  out->set_x_mm(p.x());
  out->set_y_mm(p.y());
  out->set_z_mm(p.z());
  out->set_qw(q.w());
  out->set_qx(q.x());
  out->set_qy(q.y());
  out->set_qz(q.z());
}

v1::GraspState to_proto(ObjectGrasp g) {
  switch (g) {
    case ObjectGrasp::kFree:
      return v1::GRASP_STATE_FREE;
    case ObjectGrasp::kTouched:
      return v1::GRASP_STATE_TOUCHED;
    case ObjectGrasp::kHeld:
      return v1::GRASP_STATE_HELD;
    case ObjectGrasp::kSlipping:
      return v1::GRASP_STATE_SLIPPING;
    case ObjectGrasp::kDropped:
      return v1::GRASP_STATE_DROPPED;
    case ObjectGrasp::kUnknown:
      break;
  }
  return v1::GRASP_STATE_UNSPECIFIED;
}

}  // namespace

// ---------------------------------------------------------------------------------------------

class Session : public std::enable_shared_from_this<Session> {
 public:
  Session(tcp::socket socket, Server& server, std::uint64_t id)
      : socket_(std::move(socket)),
        server_(server),
        id_(id),
        signal_(socket_.get_executor()),
        grace_(socket_.get_executor()) {
    signal_.expires_at(std::chrono::steady_clock::time_point::max());
    boost::system::error_code ec;
    const auto ep = socket_.remote_endpoint(ec);
    peer_ = ec ? std::string("?") : ep.address().to_string() + ":" + std::to_string(ep.port());
    socket_.set_option(tcp::no_delay(true), ec);
    // Synchronous writes (telemetry from the rate tick) must never block the io thread; the
    // asynchronous reads and writes are not affected by this.
    socket_.non_blocking(true, ec);
  }

  void start() {
    auto self = shared_from_this();
    asio::co_spawn(
        socket_.get_executor(), [self] { return self->reader(); }, asio::detached);
    asio::co_spawn(
        socket_.get_executor(), [self] { return self->writer(); }, asio::detached);
  }

  std::uint64_t id() const { return id_; }
  bool welcomed() const { return welcomed_; }
  const std::string& name() const { return name_; }
  bool subscribed() const { return rate_hz_ > 0; }
  bool closed() const { return closed_; }
  std::uint32_t rate_hz() const { return rate_hz_; }
  std::uint64_t generation() const { return generation_; }
  const std::string& peer() const { return peer_; }
  void welcome(std::string name) {
    welcomed_ = true;
    name_ = name.empty() ? peer_ : std::move(name);
  }

  void send(const v1::ServerMessage& m) { send_frame(frame_of(m)); }

  /// A response or job event: kept in order, up to the bound.
  void send_frame(std::shared_ptr<const std::string> frame) {
    if (closed_ || closing_) return;
    if (queue_.size() >= server_.config().limits.max_pending_events) {
      spdlog::warn("session {} ({}): {} messages unread, disconnecting (slow consumer)", id_, name_,
                   queue_.size());
      queue_.clear();
      goodbye(make_error(
          v1::SLOW_CONSUMER,
          "this client fell " + std::to_string(server_.config().limits.max_pending_events) +
              " messages behind on responses and job events and is disconnected: read faster, "
              "or subscribe at a lower rate"));
      return;
    }
    queue_.push_back(std::move(frame));
    signal_.cancel_one();
  }

  /// This tick's telemetry frame. When nothing else is on the way to the client (the usual
  /// case for a client that keeps up) it is written at once with one non-blocking send, with
  /// no wake-up of the writer; otherwise it takes the conflated slot (latest wins). A frame
  /// the socket took only in part must be finished first, so it goes to `partial_`.
  void push_telemetry(const std::shared_ptr<const std::string>& frame) {
    if (closed_ || closing_) return;
    if (!writing_ && queue_.empty() && !telemetry_ && !partial_) {
      boost::system::error_code ec;
      const std::size_t n = socket_.write_some(asio::buffer(*frame), ec);
      if (!ec && n == frame->size()) return;
      if (ec && ec != asio::error::would_block && ec != asio::error::try_again) {
        spdlog::debug("session {} ({}): write: {}", id_, name_, ec.message());
        close();
        return;
      }
      if (!ec && n > 0) {
        partial_ = frame;
        partial_offset_ = n;
        signal_.cancel_one();
        return;
      }
    }
    telemetry_ = frame;
    signal_.cancel_one();
  }

  /// Sends `reason` as a Goodbye, then closes once it is written (or after the grace).
  void goodbye(const v1::Error& reason) {
    if (closed_ || closing_) return;
    v1::ServerMessage m;
    *m.mutable_goodbye()->mutable_reason() = reason;
    queue_.push_back(frame_of(m));
    closing_ = true;
    telemetry_.reset();
    signal_.cancel_one();
    auto self = shared_from_this();
    grace_.expires_after(std::chrono::duration_cast<std::chrono::steady_clock::duration>(
        std::chrono::duration<double>(server_.config().limits.slow_client_grace_s)));
    grace_.async_wait([self](boost::system::error_code ec) {
      if (!ec) self->close();
    });
  }

  /// Joins the server's tick for `rate_hz` (one timer per rate, shared by every session at
  /// that rate); a subscription at the rate it already has changes nothing.
  void subscribe(std::uint32_t rate_hz) {
    if (rate_hz == rate_hz_) return;
    rate_hz_ = rate_hz;
    ++generation_;
    server_.join_rate(shared_from_this(), rate_hz, generation_);
  }
  /// Leaves the rate's tick (the tick drops this session at its next beat).
  void unsubscribe() {
    rate_hz_ = 0;
    ++generation_;
    telemetry_.reset();
  }

  void close() {
    if (closed_) return;
    closed_ = true;
    boost::system::error_code ec;
    socket_.shutdown(tcp::socket::shutdown_both, ec);
    socket_.close(ec);
    signal_.cancel();
    grace_.cancel();
    server_.remove(shared_from_this());
  }

  bool drained() const { return queue_.empty() && !writing_ && !partial_; }

 private:
  asio::awaitable<void> reader() {
    auto self = shared_from_this();
    std::array<char, 16384> buffer;
    FrameDecoder decoder(server_.config().limits.max_frame_bytes);
    try {
      while (!closed_) {
        const std::size_t n =
            co_await socket_.async_read_some(asio::buffer(buffer), asio::use_awaitable);
        std::string_view data(buffer.data(), n);
        while (!data.empty() && !closed_ && !closing_) {
          const FrameDecoder::Status st = decoder.next(data);
          if (st == FrameDecoder::Status::kNeedMore) break;
          if (st == FrameDecoder::Status::kFrame) {
            v1::ClientMessage m;
            if (!m.ParseFromString(decoder.body())) {
              spdlog::info("session {} ({}): malformed frame of {} bytes", id_, name_,
                           decoder.body().size());
              v1::ServerMessage out;
              *out.mutable_error() =
                  make_error(v1::MALFORMED_FRAME,
                             "a frame of " + std::to_string(decoder.body().size()) +
                                 " bytes is not a braccio.v1.ClientMessage; it was ignored");
              send(out);
              continue;
            }
            server_.handle(*this, m);
            continue;
          }
          const bool too_large = st == FrameDecoder::Status::kTooLarge;
          spdlog::info("session {} ({}): {}, closing", id_, name_,
                       too_large ? "oversized length prefix" : "invalid length prefix");
          goodbye(make_error(
              v1::FRAME_TOO_LARGE,
              too_large
                  ? "a frame announces " + std::to_string(decoder.announced_length()) +
                        " bytes, more than the limit of " +
                        std::to_string(decoder.max_frame_bytes()) + "; the connection is closed"
                  : std::string("a length prefix is longer than 5 bytes (not a 32-bit "
                                "varint); the connection is closed")));
          co_return;
        }
      }
    } catch (const boost::system::system_error& e) {
      if (e.code() != asio::error::operation_aborted && e.code() != asio::error::eof) {
        spdlog::debug("session {} ({}): read: {}", id_, name_, e.code().message());
      }
    }
    if (!closing_) close();
  }

  asio::awaitable<void> writer() {
    auto self = shared_from_this();
    std::vector<std::shared_ptr<const std::string>> batch;
    std::vector<asio::const_buffer> buffers;
    try {
      while (!closed_) {
        if (queue_.empty() && !telemetry_ && !partial_) {
          if (closing_) {
            close();
            break;
          }
          boost::system::error_code ec;
          co_await signal_.async_wait(asio::redirect_error(asio::use_awaitable, ec));
          continue;
        }
        batch.clear();
        buffers.clear();
        if (partial_) {
          buffers.emplace_back(asio::buffer(*partial_) + partial_offset_);
          batch.push_back(std::move(partial_));
          partial_.reset();
        }
        const std::size_t first = batch.size();
        while (!queue_.empty() && batch.size() < 256) {
          batch.push_back(std::move(queue_.front()));
          queue_.pop_front();
        }
        if (telemetry_) batch.push_back(std::move(telemetry_)), telemetry_.reset();
        for (std::size_t i = first; i < batch.size(); ++i)
          buffers.emplace_back(asio::buffer(*batch[i]));
        writing_ = true;
        co_await asio::async_write(socket_, buffers, asio::use_awaitable);
        writing_ = false;
      }
    } catch (const boost::system::system_error& e) {
      writing_ = false;
      if (e.code() != asio::error::operation_aborted) {
        spdlog::debug("session {} ({}): write: {}", id_, name_, e.code().message());
      }
      close();
    }
  }

  tcp::socket socket_;
  Server& server_;
  std::uint64_t id_;
  std::string peer_;
  std::string name_;
  bool welcomed_ = false;
  bool closed_ = false;
  bool closing_ = false;
  bool writing_ = false;
  std::uint32_t rate_hz_ = 0;
  std::uint64_t generation_ = 0;
  asio::steady_timer signal_;
  asio::steady_timer grace_;
  std::deque<std::shared_ptr<const std::string>> queue_;
  std::shared_ptr<const std::string> telemetry_;
  std::shared_ptr<const std::string> partial_;  // a frame the socket took in part
  std::size_t partial_offset_ = 0;
};

// ---------------------------------------------------------------------------------------------

namespace {
Planner::Options planner_options(const Config& c, const Backend& b) {
  Planner::Options o;
  o.frame_s = b.frame_s();
  o.accel_deg_s2 = c.limits.accel_deg_s2;
  o.default_speed_fraction = c.limits.default_speed_fraction;
  o.max_waypoints = c.limits.max_trajectory_waypoints;
  o.max_samples = c.limits.max_trajectory_samples;
  return o;
}
}  // namespace

Server::Server(asio::io_context& io, const Config& config, const model::ArmModel& model,
               Backend& backend)
    : io_(io),
      config_(config),
      model_(model),
      backend_(backend),
      planner_(model, planner_options(config, backend)),
      engine_(planner_, backend, config.limits,
              [this](const v1::Job& job, std::uint64_t owner) {
                // After the request that caused it has been answered.
                asio::post(io_, [this, job, owner, alive = std::weak_ptr<bool>(alive_)] {
                  if (alive.lock()) broadcast_job(job, owner);
                });
              }),
      acceptor_(io) {
  const tcp::endpoint ep(asio::ip::make_address(config.listen_address), config.port);
  acceptor_.open(ep.protocol());
  acceptor_.set_option(tcp::acceptor::reuse_address(true));
  acceptor_.bind(ep);
  acceptor_.listen(asio::socket_base::max_listen_connections);
  state_ = backend_.latest();
}

Server::~Server() { *alive_ = false; }

std::uint16_t Server::port() const { return acceptor_.local_endpoint().port(); }

void Server::start() {
  asio::co_spawn(io_, accept_loop(), asio::detached);
  std::weak_ptr<bool> alive = alive_;
  backend_.start([this, alive](const BackendState& s) {
    asio::post(io_, [this, alive, s] {
      if (alive.lock()) on_backend_state(s);
    });
  });
}

asio::awaitable<void> Server::accept_loop() {
  while (acceptor_.is_open()) {
    boost::system::error_code ec;
    tcp::socket socket =
        co_await acceptor_.async_accept(asio::redirect_error(asio::use_awaitable, ec));
    if (ec) {
      if (ec == asio::error::operation_aborted) co_return;
      spdlog::warn("accept: {}", ec.message());
      continue;
    }
    auto session = std::make_shared<Session>(std::move(socket), *this, next_session_id_++);
    spdlog::debug("session {} from {}", session->id(), session->peer());
    sessions_.insert(session);
    session->start();
  }
}

void Server::remove(const std::shared_ptr<Session>& session) {
  asio::post(io_, [this, session, alive = std::weak_ptr<bool>(alive_)] {
    if (!alive.lock()) return;
    sessions_.erase(session);
    spdlog::debug("session {} ({}) closed; {} open", session->id(), session->name(),
                  sessions_.size());
  });
}

void Server::on_backend_state(const BackendState& s) {
  state_ = s;
  state_dirty_ = true;
  engine_.on_state(s);
}

// ---------------------------------------------------------------------------------------------
// Telemetry: one tick (timer) per subscribed rate. Each beat serialises one frame, stamped with
// the rate's own seq and the wall time, and hands the same bytes to every session at that rate.

struct Server::RateGroup {
  RateGroup(asio::io_context& io, std::uint32_t r) : rate_hz(r), timer(io) {}
  std::uint32_t rate_hz;
  asio::steady_timer timer;
  std::uint64_t seq = 0;
  struct Member {
    std::shared_ptr<Session> session;
    std::uint64_t generation;  // the subscription it joined with; stale once it changes
  };
  std::vector<Member> members;
};

void Server::join_rate(const std::shared_ptr<Session>& session, std::uint32_t rate_hz,
                       std::uint64_t generation) {
  auto it = rate_groups_.find(rate_hz);
  if (it == rate_groups_.end()) {
    it = rate_groups_.emplace(rate_hz, std::make_unique<RateGroup>(io_, rate_hz)).first;
    it->second->members.push_back({session, generation});
    asio::co_spawn(io_, rate_loop(it->second.get()), asio::detached);
    return;
  }
  it->second->members.push_back({session, generation});
}

asio::awaitable<void> Server::rate_loop(RateGroup* g) {
  using clock = std::chrono::steady_clock;
  const auto period =
      std::chrono::duration_cast<clock::duration>(std::chrono::duration<double>(1.0 / g->rate_hz));
  auto next = clock::now();
  while (!shutting_down_) {
    next += period;
    const auto now = clock::now();
    if (next < now) next = now;
    g->timer.expires_at(next);
    boost::system::error_code ec;
    co_await g->timer.async_wait(asio::redirect_error(asio::use_awaitable, ec));
    if (ec == asio::error::operation_aborted && shutting_down_) break;
    // Drop the sessions that left (closed, unsubscribed or at another rate now).
    auto& ms = g->members;
    std::erase_if(ms, [g](const RateGroup::Member& m) {
      return m.session->closed() || m.session->rate_hz() != g->rate_hz ||
             m.session->generation() != m.generation;
    });
    if (ms.empty()) break;
    const std::shared_ptr<const std::string> frame = telemetry_frame(++g->seq);
    // By index: a failed write closes a session, which only marks it (it leaves at the next beat).
    for (std::size_t i = 0; i < ms.size(); ++i) ms[i].session->push_telemetry(frame);
  }
  rate_groups_.erase(g->rate_hz);  // g is gone from here on
}

std::shared_ptr<const std::string> Server::telemetry_frame(std::uint64_t seq) {
  if (state_dirty_) build_telemetry();
  v1::Telemetry* t = telemetry_msg_.mutable_telemetry();
  t->set_seq(seq);
  const std::uint64_t now = unix_ns();
  t->set_wall_time_s(static_cast<double>(now) * 1e-9);
  t->set_sent_unix_ns(now);
  return frame_of(telemetry_msg_);
}

void Server::build_telemetry() {
  telemetry_msg_.Clear();
  v1::Telemetry* t = telemetry_msg_.mutable_telemetry();
  t->set_sim_time_s(state_.time_s);
  for (double d : state_.commanded) t->add_commanded_servo_deg(d);
  if (state_.measured) {
    for (double d : *state_.measured) t->add_measured_servo_deg(d);
  }
  set_pose(t->mutable_gripper(), state_.X_WG);
  t->set_gripper_opening_mm(state_.gripper_opening_m * 1e3);
  for (const ObjectReport& o : state_.objects) {
    v1::ObjectTelemetry* ot = t->add_objects();
    ot->set_name(o.name);
    set_pose(ot->mutable_pose(), o.X_WO);
    ot->set_grasp(to_proto(o.grasp));
  }
  t->set_estop(engine_.estopped());
  if (const v1::Job* j = engine_.running()) {
    t->set_job_id(j->job_id());
    t->set_job_phase(j->phase());
    t->set_job_progress(j->progress());
  }
  t->mutable_health()->set_ok(state_.healthy);
  t->mutable_health()->set_fault(state_.fault);
  t->set_queued_jobs(static_cast<std::uint32_t>(engine_.queued()));
  state_dirty_ = false;
}

void Server::broadcast_job(const v1::Job& job, std::uint64_t owner) {
  v1::ServerMessage m;
  *m.mutable_job_event()->mutable_job() = job;
  m.mutable_job_event()->set_seq(++event_seq_);
  state_dirty_ = true;  // the telemetry's job fields changed
  auto frame = frame_of(m);
  // Copy: a slow consumer's disconnection changes the set.
  std::vector<std::shared_ptr<Session>> targets(sessions_.begin(), sessions_.end());
  for (const auto& s : targets) {
    if (s->welcomed() && (s->subscribed() || s->id() == owner)) s->send_frame(frame);
  }
}

v1::Welcome Server::welcome(std::uint64_t session_id) const {
  v1::Welcome w;
  w.set_server_version(kServerVersion);
  w.set_protocol_version(kProtocolVersion);
  w.set_backend(backend_.kind() == "mega" ? v1::BACKEND_KIND_MEGA : v1::BACKEND_KIND_TWIN);
  w.set_backend_description(backend_.description());
  const BackendCapabilities caps = backend_.capabilities();
  w.mutable_capabilities()->set_measured_joints(caps.measured_joints);
  w.mutable_capabilities()->set_object_poses(caps.object_poses);
  w.mutable_capabilities()->set_grasp_state(caps.grasp_state);
  w.mutable_capabilities()->set_gripper_pose(caps.gripper_pose);
  v1::Limits* l = w.mutable_limits();
  const model::ServoDegrees home = model::joints_to_servo(model_, model_.home());
  for (int i = 0; i < model::kJointCount; ++i) {
    const model::Joint& j = model_.actuated_joint(i);
    const model::ServoRange r = model::servo_range(model_, i);
    v1::JointLimit* jl = l->add_joints();
    jl->set_name(j.name);
    jl->set_channel(j.servo ? j.servo->channel : "M" + std::to_string(i + 1));
    jl->set_min_servo_deg(r.low_deg);
    jl->set_max_servo_deg(r.high_deg);
    jl->set_home_servo_deg(home[i]);
    jl->set_max_speed_deg_s(planner_.limits().max_speed_deg_s[i]);
    jl->set_max_accel_deg_s2(planner_.limits().max_accel_deg_s2[i]);
  }
  l->set_max_queue_depth(config_.limits.max_queue_depth);
  l->set_max_frame_bytes(config_.limits.max_frame_bytes);
  l->set_min_telemetry_rate_hz(1);
  l->set_max_telemetry_rate_hz(100);
  l->set_max_pending_events(config_.limits.max_pending_events);
  l->set_servo_frame_s(backend_.frame_s());
  l->set_max_trajectory_waypoints(config_.limits.max_trajectory_waypoints);
  const model::Workspace& ws = model_.workspace();
  w.mutable_workspace()->set_radius_mm(ws.radius * 1e3);
  w.mutable_workspace()->set_cylinder_radius_mm(ws.cylinder_radius * 1e3);
  w.mutable_workspace()->set_cylinder_height_mm(ws.cylinder_height * 1e3);
  w.mutable_workspace()->set_floor_z_mm(
      (model_.floor_guard().table_z + model_.floor_guard().margin) * 1e3);
  w.set_session_id(session_id);
  for (const std::string& n : backend_.object_names()) w.add_objects(n);
  return w;
}

void Server::handle(Session& session, const v1::ClientMessage& m) {
  v1::ServerMessage out;
  out.set_request_id(m.request_id());
  auto error = [&](v1::ErrorCode code, std::string message, std::string field = {}) {
    *out.mutable_error() = make_error(code, std::move(message), std::move(field));
  };
  if (m.body_case() != v1::ClientMessage::kHello &&
      m.body_case() != v1::ClientMessage::BODY_NOT_SET && !session.welcomed()) {
    error(v1::HELLO_REQUIRED, "send Hello (with protocol_version 1) before any other request");
    session.send(out);
    return;
  }
  switch (m.body_case()) {
    case v1::ClientMessage::kHello: {
      const v1::Hello& h = m.hello();
      if (h.protocol_version() != kProtocolVersion) {
        error(v1::PROTOCOL_VERSION_MISMATCH,
              "hello.protocol_version = " + std::to_string(h.protocol_version()) +
                  ": this server speaks " + std::to_string(kProtocolVersion),
              "hello.protocol_version");
      } else if (!config_.token.empty() && h.token() != config_.token) {
        error(v1::UNAUTHENTICATED, "hello.token does not match the gateway's auth.token",
              "hello.token");
      } else {
        session.welcome(h.client_name());
        *out.mutable_welcome() = welcome(session.id());
        spdlog::info("session {}: hello from {} ({})", session.id(), session.name(),
                     session.peer());
      }
      break;
    }
    case v1::ClientMessage::kSubmitJob: {
      if (shutting_down_) {
        error(v1::SHUTTING_DOWN, "the gateway is shutting down: no new jobs");
        break;
      }
      *out.mutable_submit_job_reply() =
          engine_.submit(m.submit_job().spec(), session.name(), session.id());
      state_dirty_ = true;
      break;
    }
    case v1::ClientMessage::kCancelJob: {
      auto r = engine_.cancel(m.cancel_job().job_id(), session.name());
      if (r) {
        *out.mutable_job() = *r;
      } else {
        *out.mutable_error() = r.error();
      }
      break;
    }
    case v1::ClientMessage::kGetJob: {
      auto r = engine_.get(m.get_job().job_id());
      if (r) {
        *out.mutable_job() = *r;
      } else {
        *out.mutable_error() = r.error();
      }
      break;
    }
    case v1::ClientMessage::kListJobs:
      *out.mutable_job_list() = engine_.list(m.list_jobs());
      break;
    case v1::ClientMessage::kEstop:
      engine_.estop(m.estop().reason(), session.name());
      state_dirty_ = true;
      out.mutable_ack();
      break;
    case v1::ClientMessage::kResetEstop:
      engine_.reset_estop(session.name());
      state_dirty_ = true;
      out.mutable_ack();
      break;
    case v1::ClientMessage::kSubscribe: {
      const std::uint32_t rate = m.subscribe().rate_hz();
      if (rate < 1 || rate > 100) {
        error(v1::INVALID_ARGUMENT,
              "subscribe.rate_hz = " + std::to_string(rate) + " is outside 1..100 Hz",
              "subscribe.rate_hz");
      } else {
        session.subscribe(rate);
        out.mutable_ack();
      }
      break;
    }
    case v1::ClientMessage::kUnsubscribe:
      session.unsubscribe();
      out.mutable_ack();
      break;
    case v1::ClientMessage::kPing: {
      v1::Pong* p = out.mutable_pong();
      p->set_client_time_ns(m.ping().client_time_ns());
      p->set_server_time_ns(unix_ns());
      p->set_payload(m.ping().payload());
      break;
    }
    case v1::ClientMessage::BODY_NOT_SET:
      error(v1::UNKNOWN_MESSAGE, "the message carries no request this server knows (protocol " +
                                     std::to_string(kProtocolVersion) +
                                     "): set one of hello, submit_job, cancel_job, get_job, "
                                     "list_jobs, estop, reset_estop, "
                                     "subscribe, unsubscribe, ping");
      break;
  }
  session.send(out);
}

void Server::shutdown(const std::string& reason) {
  if (shutting_down_) return;
  shutting_down_ = true;
  spdlog::info("shutting down: {}", reason);
  boost::system::error_code ec;
  acceptor_.close(ec);
  engine_.shutdown(reason);
  // Let the job events posted by the engine go out first, then the goodbyes.
  asio::co_spawn(
      io_,
      [this, reason]() -> asio::awaitable<void> {
        asio::steady_timer timer(io_);
        timer.expires_after(std::chrono::milliseconds(20));
        co_await timer.async_wait(asio::use_awaitable);
        std::vector<std::shared_ptr<Session>> targets(sessions_.begin(), sessions_.end());
        for (const auto& s : targets) {
          s->goodbye(make_error(v1::SHUTTING_DOWN, "the gateway is shutting down: " + reason));
        }
        const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(1);
        while (!sessions_.empty() && std::chrono::steady_clock::now() < deadline) {
          timer.expires_after(std::chrono::milliseconds(10));
          co_await timer.async_wait(asio::use_awaitable);
        }
        std::vector<std::shared_ptr<Session>> rest(sessions_.begin(), sessions_.end());
        for (const auto& s : rest) s->close();
        backend_.stop();
        io_.stop();
      },
      asio::detached);
}

}  // namespace braccio::gateway
