#pragma once
// Dispatcher: every request of every peer, answered. Hello first (protocol version, token),
// then jobs to the job engine, subscriptions to the hub, pings at once. One response per
// request, naming its request_id; an Error answer says what was wrong and what is allowed.

// <utility> first, in its own block so that clang-format keeps it there: Asio 1.74's
// awaitable.hpp uses std::exchange without including it.
#include <utility>

#include <boost/asio.hpp>
#include <functional>

#include "braccio/jobs/job_engine.hpp"
#include "braccio/server/config.hpp"
#include "braccio/server/hub.hpp"
#include "braccio/server/peer.hpp"

namespace braccio::gateway {

class Dispatcher final : public RequestHandler {
 public:
  /// `welcome` is the Welcome every client gets (its session_id set per peer);
  /// `on_jobs_changed` is called after a request that may have changed the jobs or e-stop.
  Dispatcher(boost::asio::io_context& io, const Config& config, JobEngine& engine, Hub& hub,
             v1::Welcome welcome, std::function<void()> on_jobs_changed);
  ~Dispatcher() override { *alive_ = false; }

  void handle(Peer& peer, const v1::ClientMessage& message) override;
  void closed(Peer& peer) override;
  /// From now on SubmitJob answers SHUTTING_DOWN.
  void set_shutting_down() { shutting_down_ = true; }

 private:
  boost::asio::io_context& io_;
  const Config& config_;
  JobEngine& engine_;
  Hub& hub_;
  v1::Welcome welcome_;
  std::function<void()> on_jobs_changed_;
  bool shutting_down_ = false;
  std::shared_ptr<bool> alive_ = std::make_shared<bool>(true);  // for handlers posted by closed()
};

}  // namespace braccio::gateway
