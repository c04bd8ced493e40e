#pragma once
// The client room. braccio::Client: the gateway's C++ client, for the CLI, the tests and users' own
// integration tests. Blocking calls over one TCP connection; a reader thread takes every frame as
// it arrives, hands responses to the waiting call and keeps pushed messages (job events, telemetry,
// goodbye) for the caller, or hands them to callbacks on the reader thread.
//
// Every call that fails throws ClientError: the gateway's Error (code, message, field) when
// it answered with one, or a connection error (code UNSPECIFIED) saying what to do.
// Thread-safe: calls may come from several threads. May call: the api room only.

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>
#include <thread>

#include "braccio/api.hpp"
#include "braccio/api/job_states.hpp"

namespace braccio {

class ClientError : public std::runtime_error {
 public:
  explicit ClientError(v1::Error error)
      : std::runtime_error(error.message()), error_(std::move(error)) {}
  explicit ClientError(const std::string& message) : std::runtime_error(message) {
    error_.set_message(message);
  }
  const v1::Error& error() const { return error_; }
  v1::ErrorCode code() const { return error_.code(); }

 private:
  v1::Error error_;
};

using Duration = std::chrono::steady_clock::duration;

class Client {
 public:
  struct Options {
    std::string host = "127.0.0.1";
    std::uint16_t port = 7447;
    std::string client_name = "braccio-client";
    std::string token;
    Duration timeout = std::chrono::seconds(10);  // for each request
    std::size_t telemetry_buffer = 100000;        // kept telemetry frames (oldest dropped)
  };

  /// Connects and says Hello; throws ClientError if no gateway answers or it refuses us.
  static std::unique_ptr<Client> connect(const Options& options);
  static std::unique_ptr<Client> connect(const std::string& host, std::uint16_t port,
                                         const std::string& client_name = "braccio-client");
  ~Client();
  Client(const Client&) = delete;
  Client& operator=(const Client&) = delete;

  const v1::Welcome& welcome() const { return welcome_; }

  /// Sends `message` with a fresh request id and waits for the answer (an Error answer is
  /// returned, not thrown).
  v1::ServerMessage request(v1::ClientMessage message);

  /// A REJECTED job is returned (reply.error() says why), not thrown.
  v1::SubmitJobReply submit(const v1::JobSpec& spec);
  v1::Job cancel(std::uint64_t job_id);
  v1::Job get_job(std::uint64_t job_id);
  v1::JobList list_jobs(bool include_finished = true);
  void estop(const std::string& reason = {});
  void reset_estop();
  void subscribe(std::uint32_t rate_hz);
  void unsubscribe();
  v1::Pong ping(const std::string& payload = {});

  /// Waits until the job reaches a final state (from the job events this client receives:
  /// its own jobs, or every job once subscribed) and returns it.
  v1::Job wait_job(std::uint64_t job_id, Duration timeout);
  /// Every job event received so far, in order.
  std::vector<v1::JobEvent> job_events() const;
  std::optional<v1::JobEvent> next_job_event(Duration timeout);

  /// The latest telemetry frame, if any.
  std::optional<v1::Telemetry> latest_telemetry() const;
  /// Waits for a telemetry frame newer than the last one returned by this call.
  std::optional<v1::Telemetry> next_telemetry(Duration timeout);
  std::vector<v1::Telemetry> telemetry() const;
  std::uint64_t telemetry_count() const;
  void clear_telemetry();

  void on_telemetry(std::function<void(const v1::Telemetry&)> callback);
  void on_job_event(std::function<void(const v1::JobEvent&)> callback);

  /// Stops taking bytes off the socket (to play a slow client in tests), or resumes.
  void pause_reading(bool paused);

  bool connected() const;
  /// The gateway's Goodbye, or why the connection ended.
  std::optional<v1::Error> goodbye() const;
  void close();

 private:
  Client() = default;
  void reader_loop();
  void write(const v1::ClientMessage& m);
  v1::ServerMessage expect(v1::ClientMessage m, v1::ServerMessage::BodyCase body);

  struct Impl;
  std::unique_ptr<Impl> impl_;
  Options options_;
  v1::Welcome welcome_;
  std::thread reader_;

  mutable std::mutex mutex_;
  std::condition_variable cv_;
  std::uint64_t next_request_id_ = 1;
  std::map<std::uint64_t, v1::ServerMessage> responses_;
  std::vector<v1::JobEvent> events_;
  std::size_t events_taken_ = 0;
  std::map<std::uint64_t, v1::Job> jobs_;
  std::deque<v1::Telemetry> telemetry_;
  std::optional<v1::Telemetry> latest_;
  std::uint64_t telemetry_count_ = 0;
  std::uint64_t telemetry_taken_ = 0;
  std::function<void(const v1::Telemetry&)> on_telemetry_;
  std::function<void(const v1::JobEvent&)> on_job_event_;
  bool connected_ = false;
  bool paused_ = false;
  bool closing_ = false;
  std::optional<v1::Error> goodbye_;
  std::mutex write_mutex_;
};

/// True for SUCCEEDED, FAILED, CANCELLED, REJECTED.
using gateway::is_final;

}  // namespace braccio
