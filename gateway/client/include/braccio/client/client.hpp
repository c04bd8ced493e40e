#pragma once
// The client room. braccio::Client: the gateway's C++ client, for the CLI, the tests and users' own
// integration tests. Blocking calls over one TCP connection; a reader thread takes every frame as
// it arrives, hands responses to the waiting call and keeps pushed messages (job events, telemetry,
// goodbye) for the caller, or hands them to callbacks on the reader thread.
//
// Every call that fails throws ClientError: the gateway's Error (code, message, field) when
// it answered with one, or a connection error (code UNSPECIFIED) saying what to do.
// Thread-safe: calls may come from several threads. May call: the api room only.
//
// TLS (Options::tls, for a gateway with listen.tls): OpenSSL through Asio's ssl::stream, TLS 1.2
// or later, the server's certificate verified against Options::ca_file (else the system's
// default store) and its host name (or IP address) against Options::host, with SNI set. A
// certificate that does not verify is a ClientError naming the host and OpenSSL's reason; there
// is no fallback to plain TCP. Reading and writing run on the client's own io thread (an Asio
// socket, like an SSL stream, takes one thread at a time); callbacks run on the io thread and
// must not wait for answers.
//
// Credentials and TLS settings from the environment or a file: apply_credentials() below.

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

namespace boost::system {
class error_code;
}

namespace braccio {

using boost_error_code = boost::system::error_code;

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
    std::string token;    // Hello.token: one of the gateway's auth.tokens, or empty
    bool tls = false;     // speak TLS (the gateway's listen.tls); implied by a ca_file
    std::string ca_file;  // PEM CA(s) to verify the gateway with; empty: the system's store
    Duration timeout = std::chrono::seconds(10);  // for each request
    std::size_t telemetry_buffer = 100000;        // kept telemetry frames (oldest dropped)
  };

  /// Connects (and with options.tls handshakes, within options.timeout) and says Hello; throws
  /// ClientError if no gateway answers, its certificate does not verify, or it refuses us.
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
  /// Named poses: the arm's commanded pose saved as `name`; every saved one; one deleted.
  v1::Pose save_pose(const std::string& name);
  v1::PoseList list_poses();
  void delete_pose(const std::string& name);
  void estop(const std::string& reason = {});
  void reset_estop();
  void subscribe(std::uint32_t rate_hz);
  void unsubscribe();
  v1::Pong ping(const std::string& payload = {});
  /// Makes `fault` (proto InjectFault: admin only, on a gateway whose config enables it) and
  /// returns once it is in place; else throws the gateway's Error (FAULT_INJECTION_DISABLED,
  /// PERMISSION_DENIED, INVALID_ARGUMENT naming the field).
  void inject_fault(const v1::InjectFault& fault);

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
  void start_read();  // on the io thread
  void on_read(const boost_error_code& ec, std::size_t n);
  void start_write();  // on the io thread
  void shut_down();    // on the io thread: the socket closes, the io thread ends
  void write(const v1::ClientMessage& m);
  v1::ServerMessage expect(v1::ClientMessage m, v1::ServerMessage::BodyCase body);

  struct Impl;
  std::unique_ptr<Impl> impl_;
  Options options_;
  v1::Welcome welcome_;
  std::thread io_thread_;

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
};

/// True for SUCCEEDED, FAILED, CANCELLED, REJECTED.
using gateway::is_final;

/// The settings a command line gives (each unset when not given).
struct CredentialFlags {
  std::optional<std::string> token;       // --token (visible in ps: prefer a file)
  std::optional<std::string> token_file;  // --token-file
  std::optional<std::string> ca_file;     // --ca-file
  bool tls = false;                       // --tls
};

/// Fills options.token, tls and ca_file, each from the first of: the command line (`flags`),
/// then the environment: BRACCIO_TOKEN or BRACCIO_TOKEN_FILE (not both), BRACCIO_CA_FILE,
/// BRACCIO_TLS=1 (or 0). The command line wins because it is said for this one run; the
/// environment is the shell's standing choice. Giving both a token and a token file at one level
/// is refused rather than guessed. A CA file implies TLS. A token file's first line is the token
/// (a trailing CR stripped); the file must be a regular file that neither group nor others may
/// read or write (as ssh asks of a private key), else a ClientError says how to fix it.
/// Throws ClientError naming the variable or option at fault.
void apply_credentials(Client::Options& options, const CredentialFlags& flags = {});

/// The token in `path`, checked as apply_credentials() says; `source` names it in errors
/// ("BRACCIO_TOKEN_FILE", "--token-file").
std::string read_token_file(const std::string& path, const std::string& source);

}  // namespace braccio
