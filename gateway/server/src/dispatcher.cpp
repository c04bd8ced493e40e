#include "braccio/server/dispatcher.hpp"

#include <spdlog/spdlog.h>

#include <chrono>
#include <cmath>

#include "braccio/api/error.hpp"
#include "braccio/api/protocol.hpp"
#include "braccio/server/telemetry.hpp"

namespace braccio::gateway {
Dispatcher::Dispatcher(boost::asio::io_context& io, const Config& config, JobEngine& engine,
                       Hub& hub, v1::Welcome welcome, std::function<void()> on_jobs_changed)
    : io_(io),
      config_(config),
      engine_(engine),
      hub_(hub),
      welcome_(std::move(welcome)),
      on_jobs_changed_(std::move(on_jobs_changed)) {}

void Dispatcher::closed(Peer& peer) {
  // Posted: a peer closes from inside the hub's loops.
  boost::asio::post(io_, [this, id = peer.id(), alive = std::weak_ptr<bool>(alive_)] {
    if (!alive.lock()) return;
    hub_.remove(id);
    spdlog::debug("session {} closed; {} open", id, hub_.peer_count());
  });
}

void Dispatcher::handle(Peer& peer, const v1::ClientMessage& m) {
  v1::ServerMessage out;
  out.set_request_id(m.request_id());
  auto error = [&](v1::ErrorCode code, std::string message, std::string field = {}) {
    *out.mutable_error() = make_error(code, std::move(message), std::move(field));
  };
  const auto send = [&] { peer.send(wire_frame_of(out)); };
  if (m.body_case() != v1::ClientMessage::kHello &&
      m.body_case() != v1::ClientMessage::BODY_NOT_SET && !peer.welcomed()) {
    error(v1::HELLO_REQUIRED, "send Hello (with protocol_version 1) before any other request");
    return send();
  }
  switch (m.body_case()) {
    case v1::ClientMessage::kHello: {
      const v1::Hello& h = m.hello();
      if (h.protocol_version() != kProtocolVersion) {
        error(v1::PROTOCOL_VERSION_MISMATCH,
              "hello.protocol_version = " + std::to_string(h.protocol_version()) +
                  ": this server speaks " + std::to_string(kProtocolVersion),
              "hello.protocol_version");
      } else if (h.client_name().size() > kMaxClientNameBytes) {
        error(v1::INVALID_ARGUMENT,
              "hello.client_name is " + std::to_string(h.client_name().size()) +
                  " bytes: give at most " + std::to_string(kMaxClientNameBytes),
              "hello.client_name");
      } else if (!config_.token.empty() && h.token() != config_.token) {
        error(v1::UNAUTHENTICATED, "hello.token does not match the gateway's auth.token",
              "hello.token");
      } else {
        peer.set_welcomed(h.client_name());
        *out.mutable_welcome() = welcome_;
        out.mutable_welcome()->set_session_id(peer.id());
        spdlog::info("session {}: hello from {} ({})", peer.id(), peer.name(), peer.address());
      }
      break;
    }
    case v1::ClientMessage::kSubmitJob: {
      if (shutting_down_) {
        error(v1::SHUTTING_DOWN, "the gateway is shutting down: no new jobs");
        break;
      }
      // Answered once planned, perhaps after this peer's later requests (request_id pairs
      // them); the io thread goes on meanwhile.
      engine_.submit(
          m.submit_job().spec(), peer.name(), peer.id(),
          [this, peer_id = peer.id(), request_id = m.request_id(),
           alive = std::weak_ptr<bool>(alive_)](const v1::SubmitJobReply& reply) {
            if (!alive.lock()) return;
            v1::ServerMessage answer;
            answer.set_request_id(request_id);
            *answer.mutable_submit_job_reply() = reply;
            if (auto p = hub_.find(peer_id)) p->send(wire_frame_of(answer));
            on_jobs_changed_();
          },
          m.submit_job().client_key());
      return;
    }
    case v1::ClientMessage::kCancelJob: {
      auto r = engine_.cancel(m.cancel_job().job_id(), peer.name());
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
    case v1::ClientMessage::kListJobs: {
      const v1::ListJobs& l = m.list_jobs();
      std::string bad_state;
      for (int i = 0; i < l.states_size() && bad_state.empty(); ++i) {
        if (l.states(i) == v1::JOB_STATE_UNSPECIFIED || !v1::JobState_IsValid(l.states(i)))
          bad_state = "list_jobs.states[" + std::to_string(i) + "]";
      }
      if (!bad_state.empty()) {
        error(v1::INVALID_ARGUMENT,
              bad_state +
                  " is not a job state: give QUEUED, RUNNING, SUCCEEDED, FAILED, "
                  "CANCELLED, REJECTED or INTERRUPTED",
              bad_state);
      } else if (!std::isfinite(l.since_unix_s()) || l.since_unix_s() < 0.0) {
        error(v1::INVALID_ARGUMENT,
              "list_jobs.since_unix_s must be Unix seconds >= 0 (0 = no bound)",
              "list_jobs.since_unix_s");
      } else if (!std::isfinite(l.until_unix_s()) || l.until_unix_s() < 0.0) {
        error(v1::INVALID_ARGUMENT,
              "list_jobs.until_unix_s must be Unix seconds >= 0 (0 = no bound)",
              "list_jobs.until_unix_s");
      } else {
        *out.mutable_job_list() = engine_.list(l);
      }
      break;
    }
    case v1::ClientMessage::kEstop:
      engine_.estop(m.estop().reason(), peer.name());
      on_jobs_changed_();
      out.mutable_ack();
      break;
    case v1::ClientMessage::kResetEstop:
      engine_.reset_estop(peer.name());
      on_jobs_changed_();
      out.mutable_ack();
      break;
    case v1::ClientMessage::kSubscribe: {
      const std::uint32_t rate = m.subscribe().rate_hz();
      if (rate < kMinTelemetryRateHz || rate > kMaxTelemetryRateHz) {
        error(v1::INVALID_ARGUMENT,
              "subscribe.rate_hz = " + std::to_string(rate) + " is outside " +
                  std::to_string(kMinTelemetryRateHz) + ".." + std::to_string(kMaxTelemetryRateHz) +
                  " Hz",
              "subscribe.rate_hz");
      } else {
        hub_.subscribe(peer.id(), rate);
        out.mutable_ack();
      }
      break;
    }
    case v1::ClientMessage::kUnsubscribe:
      hub_.unsubscribe(peer.id());
      out.mutable_ack();
      break;
    case v1::ClientMessage::kPing: {
      v1::Pong* p = out.mutable_pong();
      p->set_client_time_ns(m.ping().client_time_ns());
      p->set_server_time_ns(unix_time_ns());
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
  send();
}

}  // namespace braccio::gateway
