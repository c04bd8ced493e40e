#pragma once
// Server: the TCP side of the gateway (Boost.Asio, C++20 coroutines, one io thread).
//
// Each accepted connection is a Session with a reader and a writer coroutine, as in the Asio
// chat example: one write in flight per session; operation_aborted means shutdown; any other
// error closes that session only. A session's outgoing messages are of two kinds:
//   - responses and job events, kept in order up to limits.max_pending_events; past that the
//     client is told SLOW_CONSUMER and disconnected (after a grace to flush the goodbye);
//   - telemetry, conflated: one slot, the latest frame wins, so a slow reader costs nothing.
// Telemetry runs on one tick (timer) per subscribed rate, not one per session: each beat
// serialises one frame (Telemetry.seq counts that rate's beats, so a client that keeps up sees
// consecutive numbers) and hands the same bytes to every session at that rate, written at once
// with a non-blocking send when nothing else is queued for that client.
//
// The backend's frames come in on its thread and are posted to the io thread, where the job
// engine and the telemetry see them in order.

// <utility> first, in its own block so that clang-format keeps it there: Asio 1.74's
// awaitable.hpp uses std::exchange without including it.
#include <utility>

#include <boost/asio.hpp>
#include <cstdint>
#include <map>
#include <memory>
#include <set>
#include <string>

#include "braccio/api.hpp"
#include "braccio/gateway/backend.hpp"
#include "braccio/gateway/config.hpp"
#include "braccio/gateway/job_engine.hpp"
#include "braccio/gateway/planner.hpp"

namespace braccio::gateway {

inline constexpr std::uint32_t kProtocolVersion = 1;
inline constexpr const char* kServerVersion = "braccio-gateway 0.1.0";

class Session;

class Server {
 public:
  /// Binds the listening socket (throws boost::system::system_error if it cannot) but accepts
  /// nothing until start().
  Server(boost::asio::io_context& io, const Config& config, const model::ArmModel& model,
         Backend& backend);
  ~Server();

  /// The bound port (the config's, or the one the OS chose for port 0).
  std::uint16_t port() const;
  /// Starts accepting and the backend's thread.
  void start();
  /// Holds the arm, ends the jobs with `reason`, says goodbye to every client, and stops the
  /// io_context once the goodbyes are flushed (at most 1 s). Call on the io thread.
  void shutdown(const std::string& reason);

  // For sessions.
  void handle(Session& session, const v1::ClientMessage& message);
  /// Joins `session` to the telemetry tick of `rate_hz` (creating it if needed).
  void join_rate(const std::shared_ptr<Session>& session, std::uint32_t rate_hz,
                 std::uint64_t generation);
  const Config& config() const { return config_; }
  void remove(const std::shared_ptr<Session>& session);
  std::size_t session_count() const { return sessions_.size(); }

 private:
  struct RateGroup;
  boost::asio::awaitable<void> accept_loop();
  boost::asio::awaitable<void> rate_loop(RateGroup* group);
  /// This beat's frame: the latest state, with `seq` and the wall clock stamped now.
  std::shared_ptr<const std::string> telemetry_frame(std::uint64_t seq);
  void build_telemetry();
  void on_backend_state(const BackendState& state);
  void broadcast_job(const v1::Job& job, std::uint64_t owner_session);
  v1::Welcome welcome(std::uint64_t session_id) const;

  boost::asio::io_context& io_;
  Config config_;
  const model::ArmModel& model_;
  Backend& backend_;
  Planner planner_;
  JobEngine engine_;
  boost::asio::ip::tcp::acceptor acceptor_;
  std::set<std::shared_ptr<Session>> sessions_;
  std::uint64_t next_session_id_ = 1;
  std::uint64_t event_seq_ = 0;
  BackendState state_;
  bool state_dirty_ = true;
  v1::ServerMessage telemetry_msg_;  // the latest state's telemetry, rebuilt when dirty
  std::map<std::uint32_t, std::unique_ptr<RateGroup>> rate_groups_;
  bool shutting_down_ = false;
  std::shared_ptr<bool> alive_ = std::make_shared<bool>(true);
};

}  // namespace braccio::gateway
