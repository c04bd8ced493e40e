#pragma once
// The server room: the gateway's network side and the one place its rooms are put together.
//
// Owns: the config (config.hpp), the acceptor and the assembly of planner, job store, job
// engine, hub and dispatcher (this file), the hub of peers and telemetry rates (hub.hpp), the
// Peer seam (peer.hpp) and its TCP and WebSocket implementations (tcp_session.hpp,
// web_session.hpp, with the web port's static files), request dispatch
// (dispatcher.hpp), and the mapping of backend states to telemetry (telemetry.hpp). May call:
// jobs, planning, backends (the contract), api. Boost.Asio with C++20 coroutines, one io
// thread.
//
// Server: the backend's servo frames come in on its thread and are posted to the io thread,
// where the job engine and the telemetry see them in order. With listen.tls, the TCP port and
// the web port (https, wss) both serve the certificate of listen.tls.

// <utility> first, in its own block so that clang-format keeps it there: Asio 1.74's
// awaitable.hpp uses std::exchange without including it.
#include <utility>

#include <boost/asio.hpp>
#include <boost/asio/ssl.hpp>
#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>

#include "braccio/api.hpp"
#include "braccio/backends/backend.hpp"
#include "braccio/jobs/job_engine.hpp"
#include "braccio/jobs/job_store.hpp"
#include "braccio/jobs/pose_book.hpp"
#include "braccio/planning/planner.hpp"
#include "braccio/server/config.hpp"
#include "braccio/server/dispatcher.hpp"
#include "braccio/server/hub.hpp"
#include "braccio/server/memory_budget.hpp"
#include "braccio/server/metrics.hpp"

namespace braccio::gateway {

/// The planner's options from the config, at the backend's servo frame period.
Planner::Options planner_options(const LimitsConfig& limits, double servo_frame_s);

class Server {
 public:
  /// Binds the listening socket (throws std::runtime_error naming the address and port if it
  /// cannot) but accepts nothing until start(). The model and the backend must outlive the server.
  Server(boost::asio::io_context& io, const Config& config, const model::ArmModel& model,
         Backend& backend);
  ~Server();

  /// The bound port (the config's, or the one the OS chose for port 0).
  std::uint16_t port() const;
  /// The web port (config.web; the OS's choice for port 0), or 0 when web.enabled is off.
  std::uint16_t web_port() const;
  /// Starts accepting and the backend's thread.
  void start();
  /// Holds the arm, ends the jobs with `reason`, says goodbye to every client, and stops the
  /// io_context once the goodbyes are flushed (at most 1 s). Call on the io thread.
  void shutdown(const std::string& reason);

  /// The sessions open now; any thread may ask.
  std::size_t session_count() const { return hub_.peer_count(); }
  /// What the clients hold now (memory_budget.hpp). On the io thread.
  const MemoryBudget& memory() const { return *budget_; }

 private:
  /// Accepts on `acceptor`, giving each connection to `serve`.
  boost::asio::awaitable<void> accept_loop(boost::asio::ip::tcp::acceptor& acceptor,
                                           std::function<void(boost::asio::ip::tcp::socket)> serve);
  void serve_tcp(boost::asio::ip::tcp::socket socket);
  void serve_web(boost::asio::ip::tcp::socket socket);
  /// Makes `peer` (started) a member of the hub; past limits.max_connections it is told
  /// OVERLOADED.
  void admit(const std::shared_ptr<Peer>& peer);
  /// This beat's telemetry: the latest state, with `seq` and the wall clock stamped now.
  WireFrame telemetry_frame(std::uint64_t seq);
  void build_telemetry();
  void on_backend_state(const BackendState& state);
  /// Counts a job's submission or end for /metrics.
  void count_job(const v1::Job& job);
  void count_estop();
  /// The figures /metrics and /healthz show (metrics.hpp). On the io thread.
  GatewayMetrics metrics();

  boost::asio::io_context& io_;
  Config config_;
  std::shared_ptr<MemoryBudget> budget_;  // limits.max_total_pending_bytes, over every peer
  Backend& backend_;
  Planner planner_;
  std::unique_ptr<JobStore> store_;  // the journal (config.journal), or in memory
  JobEngine engine_;
  PoseBook poses_;  // in store_
  Hub hub_;
  Dispatcher dispatcher_;
  std::unique_ptr<boost::asio::ssl::context> tls_;  // listen.tls, for the TCP port
  boost::asio::ip::tcp::acceptor acceptor_;
  boost::asio::ip::tcp::acceptor web_acceptor_;  // open when web.enabled
  std::uint64_t next_session_id_ = 1;
  BackendState state_;
  bool state_dirty_ = true;
  v1::ServerMessage telemetry_msg_;  // the latest state's telemetry, rebuilt when dirty
  bool shutting_down_ = false;
  std::shared_ptr<bool> alive_ = std::make_shared<bool>(true);
  // Web connections not (yet) upgraded, bounded by limits.max_connections as the peers are.
  std::shared_ptr<std::size_t> http_sessions_ = std::make_shared<std::size_t>(0);
  // For /metrics, since start.
  const std::chrono::steady_clock::time_point started_ = std::chrono::steady_clock::now();
  std::map<std::string, std::uint64_t> jobs_finished_;
  std::uint64_t jobs_submitted_ = 0;
  std::uint64_t estops_ = 0;
  bool was_estopped_ = false;
  std::uint64_t telemetry_frames_ = 0;
};

}  // namespace braccio::gateway
