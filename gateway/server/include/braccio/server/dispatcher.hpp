#pragma once
// Dispatcher: every request of every peer, answered. Hello first (protocol version, token),
// then jobs to the job engine, subscriptions to the hub, pings at once. It keeps each
// session's identity and role (auth.hpp): a request the role may not make is answered
// PERMISSION_DENIED; a wrong token an Error UNAUTHENTICATED and a Goodbye, and a Hello from an
// address that sent wrong tokens is held on a timer (HelloThrottle) before it is checked, with
// the requests behind it. One response per
// request, naming its request_id; an Error answer says what was wrong and what is allowed.
// InjectFault (admin) is checked field by field and handed to the backend only where the config
// turns injection on (faults.injection) and the backend makes that fault; each one is logged
// with who asked.

// <utility> first, in its own block so that clang-format keeps it there: Asio 1.74's
// awaitable.hpp uses std::exchange without including it.
#include <utility>

#include <boost/asio.hpp>
#include <deque>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <unordered_map>

#include "braccio/jobs/job_engine.hpp"
#include "braccio/jobs/pose_book.hpp"
#include "braccio/server/auth.hpp"
#include "braccio/server/config.hpp"
#include "braccio/server/hub.hpp"
#include "braccio/server/peer.hpp"

namespace braccio::gateway {

/// One request of the API: a member of ClientMessage.body.
struct RequestKind {
  std::string name;           // the member's, as errors name the request: "submit_job"
  std::optional<Role> needs;  // its needs_role in api.proto; none for Hello
};
struct RequestTable {
  std::unordered_map<int, RequestKind> by_case;  // by field number, i.e. BodyCase
  std::string names;  // "hello, submit_job, ...": every member, in the .proto's order
};
/// The requests, read once from api.proto's descriptor. Throws std::logic_error if a member
/// of ClientMessage.body has no needs_role (a request added without saying its role).
const RequestTable& request_table();

class Dispatcher final : public RequestHandler {
 public:
  /// `welcome` is the Welcome every client gets (its session_id set per peer);
  /// `on_jobs_changed` is called after a request that may have changed the jobs or e-stop;
  /// `backend` makes the faults InjectFault asks for (none: every InjectFault is refused). It
  /// must outlive the dispatcher.
  Dispatcher(boost::asio::io_context& io, const Config& config, JobEngine& engine, PoseBook& poses,
             Hub& hub, v1::Welcome welcome, std::function<void()> on_jobs_changed,
             Backend* backend = nullptr);
  ~Dispatcher() override { *alive_ = false; }

  void handle(Peer& peer, const v1::ClientMessage& message) override;
  void closed(Peer& peer) override;
  /// From now on SubmitJob answers SHUTTING_DOWN.
  void set_shutting_down() { shutting_down_ = true; }

 private:
  struct Session {
    Role role = Role::kObserver;
    std::string identity;  // the token's name (a tokenless gateway: the Hello's client name)
  };
  struct HeldHello {
    std::unique_ptr<boost::asio::steady_timer> timer;
    std::deque<v1::ClientMessage> messages;  // the Hello, then what the peer sent after it
  };
  /// Whether `m` waits behind a held Hello of `peer` (or is a Hello that must wait itself).
  bool hold_if_throttled(Peer& peer, const v1::ClientMessage& m);
  void release_held(std::uint64_t peer_id);
  /// Answers a Hello; the token decides the session's identity and role.
  void hello(Peer& peer, const v1::Hello& h, v1::ServerMessage& out);
  /// Fills `out` with PERMISSION_DENIED and returns false if the session may not make `m`.
  bool permitted(const Peer& peer, const v1::ClientMessage& m, v1::ServerMessage& out);
  const std::string& identity_of(const Peer& peer) const;
  /// Checks an InjectFault and puts it in place; fills `out` with the Ack or the Error.
  void inject_fault(const Peer& peer, const v1::InjectFault& f, v1::ServerMessage& out);

  boost::asio::io_context& io_;
  const Config& config_;
  JobEngine& engine_;
  PoseBook& poses_;
  Hub& hub_;
  v1::Welcome welcome_;
  std::function<void()> on_jobs_changed_;
  Backend* backend_ = nullptr;
  bool shutting_down_ = false;
  std::unordered_map<std::uint64_t, Session> sessions_;  // welcomed peers
  HelloThrottle throttle_;
  std::unordered_map<std::uint64_t, HeldHello> held_;
  std::uint64_t releasing_ = 0;  // the peer whose held Hello is being answered
  std::shared_ptr<bool> alive_ = std::make_shared<bool>(true);  // for handlers posted by closed()
};

}  // namespace braccio::gateway
