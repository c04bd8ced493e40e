#include "braccio/server/dispatcher.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <stdexcept>

#include "braccio/api/error.hpp"
#include "braccio/api/protocol.hpp"
#include "braccio/server/telemetry.hpp"

namespace braccio::gateway {
namespace {

// Who makes each fault, for the refusal on a backend that does not.
const char* makers_of(FaultInjection::Kind kind) {
  switch (kind) {
    case FaultInjection::Kind::kLinkSilence:
    case FaultInjection::Kind::kLinkNoise:
      return "the Mega backend on its emulator (backend.mega.emulator), never on a board";
    case FaultInjection::Kind::kServoStall:
    case FaultInjection::Kind::kObjectSlip:
      return "the twin backend (backend.kind: twin) or the Mega's emulator with its twin "
             "(backend.mega.emulator.scene)";
    case FaultInjection::Kind::kClear:
      break;
  }
  return "every backend that makes any fault";
}

std::string fixed(double v, int digits) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", digits, v);
  return buf;
}

// A peer may pile up requests behind a held Hello; past this many it is not worth keeping.
constexpr std::size_t kMaxHeldMessages = 64;

}  // namespace

const RequestTable& request_table() {
  static const RequestTable table = [] {
    RequestTable t;
    const google::protobuf::OneofDescriptor* body =
        v1::ClientMessage::descriptor()->FindOneofByName("body");
    for (int i = 0; i < body->field_count(); ++i) {
      const google::protobuf::FieldDescriptor* field = body->field(i);
      const google::protobuf::FieldOptions& options = field->options();
      if (!options.HasExtension(v1::needs_role))
        throw std::logic_error("api.proto: ClientMessage." + field->name() +
                               " has no needs_role: say which role the request needs");
      t.by_case[field->number()] =
          RequestKind{field->name(), from_wire(options.GetExtension(v1::needs_role))};
      t.names += (i == 0 ? "" : ", ") + field->name();
    }
    return t;
  }();
  return table;
}

Dispatcher::Dispatcher(boost::asio::io_context& io, const Config& config, JobEngine& engine,
                       PoseBook& poses, Hub& hub, v1::Welcome welcome,
                       std::function<void()> on_jobs_changed, Backend* backend)
    : io_(io),
      config_(config),
      engine_(engine),
      poses_(poses),
      hub_(hub),
      welcome_(std::move(welcome)),
      on_jobs_changed_(std::move(on_jobs_changed)),
      backend_(backend) {
  request_table();  // read now: a request with no role stops the gateway at its start
}

void Dispatcher::closed(Peer& peer) {
  // Posted: a peer closes from inside the hub's loops.
  boost::asio::post(io_, [this, id = peer.id(), alive = std::weak_ptr<bool>(alive_)] {
    if (!alive.lock()) return;
    sessions_.erase(id);
    held_.erase(id);
    hub_.remove(id);
    spdlog::debug("session {} closed; {} open", id, hub_.peer_count());
  });
}

const std::string& Dispatcher::identity_of(const Peer& peer) const {
  const auto it = sessions_.find(peer.id());
  return it == sessions_.end() ? peer.name() : it->second.identity;
}

bool Dispatcher::hold_if_throttled(Peer& peer, const v1::ClientMessage& m) {
  if (auto held = held_.find(peer.id()); held != held_.end()) {
    if (held->second.messages.size() < kMaxHeldMessages) held->second.messages.push_back(m);
    return true;
  }
  if (m.body_case() != v1::ClientMessage::kHello || config_.tokens.empty() ||
      releasing_ == peer.id())
    return false;
  const auto now = HelloThrottle::Clock::now();
  const auto turn = throttle_.admit_at(host_of(peer.address()), now);
  if (turn <= now) return false;
  // Checked later, on a timer: the io thread goes on serving everyone else meanwhile.
  HeldHello& held = held_[peer.id()];
  held.messages.push_back(m);
  held.timer = std::make_unique<boost::asio::steady_timer>(io_, turn);
  held.timer->async_wait(
      [this, id = peer.id(), alive = std::weak_ptr<bool>(alive_)](boost::system::error_code ec) {
        if (!ec && alive.lock()) release_held(id);
      });
  spdlog::info("session {} ({}): Hello held {} ms (wrong tokens from this address)", peer.id(),
               peer.address(),
               std::chrono::duration_cast<std::chrono::milliseconds>(turn - now).count());
  return true;
}

void Dispatcher::release_held(std::uint64_t peer_id) {
  auto it = held_.find(peer_id);
  if (it == held_.end()) return;
  std::deque<v1::ClientMessage> messages = std::move(it->second.messages);
  held_.erase(it);
  const std::shared_ptr<Peer> peer = hub_.find(peer_id);
  releasing_ = peer_id;
  for (const v1::ClientMessage& m : messages) {
    if (!peer || peer->closed()) break;
    handle(*peer, m);
  }
  releasing_ = 0;
}

void Dispatcher::hello(Peer& peer, const v1::Hello& h, v1::ServerMessage& out) {
  Session session{Role::kAdmin, h.client_name().empty() ? peer.address() : h.client_name()};
  if (!config_.tokens.empty()) {
    const std::string host = host_of(peer.address());
    const AccessToken* token = find_token(config_.tokens, h.token());
    if (!token) {
      throttle_.failed(host, HelloThrottle::Clock::now());
      spdlog::warn("session {} ({}): a Hello with a wrong token, closing", peer.id(),
                   peer.address());
      const v1::Error refused = make_error(
          v1::UNAUTHENTICATED,
          std::string(h.token().empty() ? "hello.token is empty" : "hello.token is not one") +
              " of this gateway's tokens (auth.tokens): the connection is closed, and Hellos "
              "from this address are answered more slowly after each wrong token",
          "hello.token");
      *out.mutable_error() = refused;
      peer.send(wire_frame_of(out));
      peer.goodbye(refused);
      out.Clear();
      return;
    }
    throttle_.succeeded(host);
    session = Session{token->role, token->name};
  }
  peer.set_welcomed(h.client_name());
  *out.mutable_welcome() = welcome_;
  out.mutable_welcome()->set_session_id(peer.id());
  out.mutable_welcome()->set_role(to_wire(session.role));
  out.mutable_welcome()->set_identity(session.identity);
  fill_journal_health(engine_, *out.mutable_welcome()->mutable_journal());
  spdlog::info("session {}: hello from {} ({}) as {}, {}", peer.id(), h.client_name(),
               peer.address(), session.identity, role_name(session.role));
  sessions_[peer.id()] = std::move(session);
}

bool Dispatcher::permitted(const Peer& peer, const v1::ClientMessage& m, v1::ServerMessage& out) {
  const auto& by_case = request_table().by_case;
  const auto request = by_case.find(m.body_case());
  const auto it = sessions_.find(peer.id());
  if (request == by_case.end() || !request->second.needs || it == sessions_.end()) return true;
  const RequestKind& kind = request->second;
  const Session& s = it->second;
  std::string why;
  if (s.role < *kind.needs) {
    why = kind.name + " needs the " + std::string(role_name(*kind.needs)) + " role";
  } else if (m.body_case() == v1::ClientMessage::kCancelJob && s.role < Role::kAdmin) {
    // An operator cancels its own jobs only; an unknown id is the engine's to answer.
    auto job = engine_.get(m.cancel_job().job_id());
    if (job && job->submitted_by() != s.identity)
      why = "job " + std::to_string(job->job_id()) + " was submitted by '" + job->submitted_by() +
            "': cancelling another's job needs the admin role";
  }
  if (why.empty()) return true;
  *out.mutable_error() =
      make_error(v1::PERMISSION_DENIED,
                 why + "; this session is '" + s.identity + "', " + std::string(role_name(s.role)));
  return false;
}

void Dispatcher::inject_fault(const Peer& peer, const v1::InjectFault& f, v1::ServerMessage& out) {
  const auto error = [&](v1::ErrorCode code, std::string message, std::string field = {}) {
    *out.mutable_error() = make_error(code, std::move(message), std::move(field));
  };
  if (!config_.faults.injection || backend_ == nullptr) {
    return error(v1::FAULT_INJECTION_DISABLED,
                 "this gateway makes no faults on demand: its config does not enable them "
                 "(faults: {injection: true}, for test configs only)");
  }
  const std::optional<FaultInjection::Kind> kind = fault_kind_of(f.kind());
  if (!kind) {
    return error(v1::INVALID_ARGUMENT,
                 "inject_fault.kind = " + std::to_string(static_cast<int>(f.kind())) +
                     " is not a fault: give LINK_SILENCE, LINK_NOISE, SERVO_STALL, OBJECT_SLIP "
                     "or CLEAR",
                 "inject_fault.kind");
  }
  const std::vector<FaultInjection::Kind> makes = backend_->injectable_faults();
  if (std::find(makes.begin(), makes.end(), *kind) == makes.end()) {
    std::string enabled;
    for (FaultInjection::Kind k : makes)
      enabled += (enabled.empty() ? "" : ", ") + std::string(to_string(k));
    return error(v1::FAULT_INJECTION_DISABLED,
                 std::string("this backend (") + to_string(backend_->kind()) + ") cannot make a " +
                     to_string(*kind) + ": " + makers_of(*kind) + " can" +
                     (enabled.empty() ? "; this one makes none" : "; this one makes: " + enabled));
  }
  FaultInjection fault;
  fault.kind = *kind;
  std::string what = to_string(*kind);
  const auto rate_ok = [&](double rate, const char* name) {
    if (std::isfinite(rate) && rate >= 0.0 && rate <= 0.5) return true;
    error(v1::INVALID_ARGUMENT,
          std::string("inject_fault.") + name + " = " + fixed(rate, 3) +
              " is outside 0..0.5 (a fraction of the bytes, each way)",
          std::string("inject_fault.") + name);
    return false;
  };
  switch (*kind) {
    case FaultInjection::Kind::kLinkSilence:
      if (f.duration_ms() < 1 || f.duration_ms() > 60000) {
        return error(v1::INVALID_ARGUMENT,
                     "inject_fault.duration_ms = " + std::to_string(f.duration_ms()) +
                         " is outside 1..60000 ms for a link silence",
                     "inject_fault.duration_ms");
      }
      fault.duration_s = f.duration_ms() * 1e-3;
      what += " for " + std::to_string(f.duration_ms()) + " ms";
      break;
    case FaultInjection::Kind::kLinkNoise:
      if (!rate_ok(f.corrupt_rate(), "corrupt_rate") || !rate_ok(f.drop_rate(), "drop_rate"))
        return;
      if (f.corrupt_rate() == 0.0 && f.drop_rate() == 0.0) {
        return error(v1::INVALID_ARGUMENT,
                     "link noise with inject_fault.corrupt_rate and drop_rate both 0 is no noise: "
                     "give either above 0 (at most 0.5)",
                     "inject_fault.corrupt_rate");
      }
      if (f.duration_ms() > 60000) {
        return error(v1::INVALID_ARGUMENT,
                     "inject_fault.duration_ms = " + std::to_string(f.duration_ms()) +
                         " is outside 0..60000 ms for link noise (0: until CLEAR)",
                     "inject_fault.duration_ms");
      }
      fault.duration_s = f.duration_ms() * 1e-3;
      fault.corrupt_rate = f.corrupt_rate();
      fault.drop_rate = f.drop_rate();
      what += ", corrupt " + fixed(f.corrupt_rate(), 3) + " drop " + fixed(f.drop_rate(), 3) +
              (f.duration_ms() == 0 ? std::string(" until cleared")
                                    : " for " + std::to_string(f.duration_ms()) + " ms");
      break;
    case FaultInjection::Kind::kServoStall: {
      const std::string& c = f.channel();
      if (c.size() != 2 || c[0] != 'M' || c[1] < '1' || c[1] > '6') {
        return error(v1::INVALID_ARGUMENT,
                     "inject_fault.channel = '" + c + "' is not a servo: give M1..M6",
                     "inject_fault.channel");
      }
      fault.servo_index = c[1] - '1';
      what += " of " + c;
      break;
    }
    case FaultInjection::Kind::kObjectSlip: {
      const std::vector<std::string> names = backend_->object_names();
      if (std::find(names.begin(), names.end(), f.object()) == names.end()) {
        std::string list;
        for (const std::string& n : names) list += (list.empty() ? "" : ", ") + n;
        return error(v1::INVALID_ARGUMENT,
                     "inject_fault.object = '" + f.object() +
                         "' is not one of the scene's objects: give " +
                         (list.empty() ? std::string("(none here)") : list),
                     "inject_fault.object");
      }
      if (!slip_friction_ok(f.friction())) {
        return error(v1::INVALID_ARGUMENT,
                     "inject_fault.friction = " + fixed(f.friction(), 3) +
                         " is outside 0..1 (the friction coefficient; the scene's is about 1)",
                     "inject_fault.friction");
      }
      fault.object = f.object();
      fault.friction = f.friction();
      what += " of the " + f.object() + " to friction " + fixed(f.friction(), 3);
      break;
    }
    case FaultInjection::Kind::kClear:
      break;
  }
  if (std::optional<std::string> why = backend_->inject_fault(fault)) {
    return error(v1::FAULT_INJECTION_DISABLED, "the backend cannot make this fault now: " + *why);
  }
  spdlog::warn("session {}: fault injected by {}: {}", peer.id(), identity_of(peer), what);
  out.mutable_ack();
}

namespace {

// A request's answer: the value into the body `field` names, or its error.
template <typename T, typename Field>
void answer(v1::ServerMessage& out, const Expected<T, v1::Error>& result, Field field) {
  if (result) {
    *(out.*field)() = *result;
  } else {
    *out.mutable_error() = result.error();
  }
}

}  // namespace

void Dispatcher::handle(Peer& peer, const v1::ClientMessage& m) {
  if (hold_if_throttled(peer, m)) return;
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
  if (!permitted(peer, m, out)) return send();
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
      } else {
        hello(peer, h, out);
        if (out.body_case() == v1::ServerMessage::BODY_NOT_SET) return;  // refused and closed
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
          m.submit_job().spec(), identity_of(peer), peer.id(),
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
    case v1::ClientMessage::kInjectFault:
      inject_fault(peer, m.inject_fault(), out);
      break;
    case v1::ClientMessage::kCancelJob:
      answer(out, engine_.cancel(m.cancel_job().job_id(), identity_of(peer)),
             &v1::ServerMessage::mutable_job);
      break;
    case v1::ClientMessage::kGetJob:
      answer(out, engine_.get(m.get_job().job_id()), &v1::ServerMessage::mutable_job);
      break;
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
    case v1::ClientMessage::kSavePose:
      answer(out, poses_.save(m.save_pose().name(), engine_.commanded(), identity_of(peer)),
             &v1::ServerMessage::mutable_pose);
      break;
    case v1::ClientMessage::kListPoses:
      answer(out, poses_.list(), &v1::ServerMessage::mutable_pose_list);
      break;
    case v1::ClientMessage::kDeletePose:
      if (auto why = poses_.remove(m.delete_pose().name())) {
        *out.mutable_error() = *why;
      } else {
        out.mutable_ack();
      }
      break;
    case v1::ClientMessage::kEstop:
      engine_.estop(m.estop().reason(), identity_of(peer));
      on_jobs_changed_();
      out.mutable_ack();
      break;
    case v1::ClientMessage::kResetEstop:
      engine_.reset_estop(identity_of(peer));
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
                                     std::to_string(kProtocolVersion) + "): set one of " +
                                     request_table().names);
      break;
  }
  send();
}

}  // namespace braccio::gateway
