#include "braccio/client/client.hpp"

#include <sys/stat.h>

#include <array>
#include <boost/asio.hpp>
#include <boost/asio/ssl.hpp>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <utility>  // before Asio: 1.74's awaitable.hpp uses std::exchange without it

#include "braccio/api/wire_frame.hpp"

namespace braccio {

namespace asio = boost::asio;
namespace ssl = asio::ssl;
using asio::ip::tcp;

struct Client::Impl {
  asio::io_context io;
  tcp::socket plain{io};                          // without TLS
  std::unique_ptr<ssl::context> tls_context;      // with TLS
  std::unique_ptr<ssl::stream<tcp::socket>> tls;  // with TLS
  tcp::socket& socket() { return tls ? tls->next_layer() : plain; }
  template <typename F>
  void with_stream(F&& f) {
    if (tls)
      f(*tls);
    else
      f(plain);
  }

  // The io thread's own, touched nowhere else.
  gateway::WireFrameDecoder decoder{64u << 20};
  std::array<char, 65536> buffer{};
  bool reading = false;
  bool shut = false;
  std::deque<std::string> writes;  // the front one is in flight
  asio::steady_timer close_timer{io};
  bool close_when_written = false;
};

namespace {

std::string where_of(const Client::Options& o) { return o.host + ":" + std::to_string(o.port); }

// Sets up `stream` to verify the gateway's certificate for `host` (a DNS name, with SNI, or an
// IP address, checked against the certificate's IP entries).
void expect_host(ssl::stream<tcp::socket>& stream, const std::string& host) {
  SSL* ssl = stream.native_handle();
  boost::system::error_code ec;
  asio::ip::make_address(host, ec);
  const bool ok = ec ? (SSL_set1_host(ssl, host.c_str()) == 1 &&
                        SSL_ctrl(ssl, SSL_CTRL_SET_TLSEXT_HOSTNAME, TLSEXT_NAMETYPE_host_name,
                                 const_cast<char*>(host.c_str())) == 1)
                     : X509_VERIFY_PARAM_set1_ip_asc(SSL_get0_param(ssl), host.c_str()) == 1;
  if (!ok) throw ClientError("TLS: cannot check the gateway's certificate for '" + host + "'");
  stream.set_verify_mode(ssl::verify_peer);
}

// Why a TLS handshake with the gateway failed, in words a person can act on.
std::string handshake_failure(const Client::Options& o, ssl::stream<tcp::socket>& stream,
                              const boost::system::error_code& ec) {
  const std::string where = where_of(o);
  const long verify = SSL_get_verify_result(stream.native_handle());
  const std::string trusted =
      o.ca_file.empty() ? "the system's default CA store" : "the CA file " + o.ca_file;
  if (verify != X509_V_OK) {
    return "TLS: the gateway at " + where + " is not trusted: its certificate does not verify (" +
           X509_verify_cert_error_string(verify) + ") for host '" + o.host + "' against " +
           trusted +
           ". Give the CA that signed the gateway's certificate (--ca-file or BRACCIO_CA_FILE), "
           "and connect by a name the certificate holds";
  }
  return "TLS: the handshake with the gateway at " + where + " failed: " + ec.message() +
         " (does its config set listen.tls? a plain gateway: leave out --tls and BRACCIO_TLS)";
}

}  // namespace

std::unique_ptr<Client> Client::connect(const std::string& host, std::uint16_t port,
                                        const std::string& name) {
  Options o;
  o.host = host;
  o.port = port;
  o.client_name = name;
  return connect(o);
}

std::unique_ptr<Client> Client::connect(const Options& options) {
  std::unique_ptr<Client> c(new Client());
  c->options_ = options;
  c->options_.tls = options.tls || !options.ca_file.empty();
  c->impl_ = std::make_unique<Impl>();
  Impl& impl = *c->impl_;
  const std::string where = where_of(options);
  if (c->options_.tls) {
    impl.tls_context = std::make_unique<ssl::context>(ssl::context::tls_client);
    impl.tls_context->set_options(ssl::context::default_workarounds | ssl::context::no_sslv2 |
                                  ssl::context::no_sslv3 | ssl::context::no_tlsv1 |
                                  ssl::context::no_tlsv1_1);
    boost::system::error_code ec;
    if (options.ca_file.empty()) {
      impl.tls_context->set_default_verify_paths(ec);
      if (ec) throw ClientError("TLS: cannot load the system's CA store: " + ec.message());
    } else if (impl.tls_context->load_verify_file(options.ca_file, ec)) {
      throw ClientError("TLS: cannot load the CA file " + options.ca_file + ": " + ec.message() +
                        " (a PEM file of CA certificates)");
    }
    impl.tls = std::make_unique<ssl::stream<tcp::socket>>(impl.io, *impl.tls_context);
    expect_host(*impl.tls, options.host);
  }
  try {
    tcp::resolver resolver(impl.io);
    asio::connect(impl.socket(), resolver.resolve(options.host, std::to_string(options.port)));
    impl.socket().set_option(tcp::no_delay(true));
  } catch (const boost::system::system_error& e) {
    throw ClientError("no gateway at " + where + ": " + e.code().message() +
                      " (start one with: braccio-gateway --config assets/config/twin.yaml)");
  }
  if (impl.tls) {
    // On this thread, bounded by the request timeout: a server that never answers is an error.
    std::optional<boost::system::error_code> result;
    impl.tls->async_handshake(ssl::stream_base::client,
                              [&](const boost::system::error_code& ec) { result = ec; });
    impl.io.run_for(options.timeout);
    if (!result) {
      boost::system::error_code ignored;
      impl.socket().close(ignored);
      impl.io.run();  // the handshake's handler, aborted
      throw ClientError(
          "TLS: the gateway at " + where + " did not complete a handshake within " +
          std::to_string(
              std::chrono::duration_cast<std::chrono::milliseconds>(options.timeout).count()) +
          " ms (is it a TLS port?)");
    }
    if (*result) throw ClientError(handshake_failure(c->options_, *impl.tls, *result));
    impl.io.restart();
  }
  c->connected_ = true;
  c->io_thread_ = std::thread([p = c.get()] {
    auto guard = asio::make_work_guard(p->impl_->io);
    p->start_read();
    p->impl_->io.run();
  });
  v1::ClientMessage hello;
  hello.mutable_hello()->set_client_name(options.client_name);
  hello.mutable_hello()->set_token(options.token);
  hello.mutable_hello()->set_protocol_version(1);
  c->welcome_ = c->expect(hello, v1::ServerMessage::kWelcome).welcome();
  return c;
}

Client::~Client() { close(); }

void Client::close() {
  {
    std::lock_guard lock(mutex_);
    if (!closing_) {
      closing_ = true;
      paused_ = false;
    }
  }
  cv_.notify_all();
  if (!io_thread_.joinable()) return;
  if (io_thread_.get_id() == std::this_thread::get_id()) {
    shut_down();  // from a callback: the io thread ends when it returns
    return;
  }
  // What is written goes out first (at most 1 s), then the socket closes.
  asio::post(impl_->io, [this] {
    if (impl_->writes.empty()) {
      shut_down();
      return;
    }
    impl_->close_when_written = true;
    impl_->close_timer.expires_after(std::chrono::seconds(1));
    impl_->close_timer.async_wait([this](const boost::system::error_code& ec) {
      if (!ec) shut_down();
    });
  });
  io_thread_.join();
}

void Client::shut_down() {
  Impl& impl = *impl_;
  if (impl.shut) return;
  impl.shut = true;
  boost::system::error_code ec;
  impl.close_timer.cancel();
  impl.socket().shutdown(tcp::socket::shutdown_both, ec);
  impl.socket().close(ec);
  impl.io.stop();
  {
    std::lock_guard lock(mutex_);
    connected_ = false;
  }
  cv_.notify_all();
}

void Client::write(const v1::ClientMessage& m) {
  std::string frame = gateway::encode_wire_frame(m);
  // Through the io thread, on plain TCP as over TLS: an Asio socket is not safe for shared use,
  // and a blocking write on the caller's thread beside the io thread's pending read raced on
  // the socket's own state (ThreadSanitizer, issue 29). A lost connection is then seen by the
  // waiting call, as the write's error ends the connection below.
  asio::post(impl_->io, [this, frame = std::move(frame)]() mutable {
    if (impl_->shut) return;
    impl_->writes.push_back(std::move(frame));
    if (impl_->writes.size() == 1) start_write();
  });
}

void Client::start_write() {
  impl_->with_stream([this](auto& stream) {
    asio::async_write(
        stream, asio::buffer(impl_->writes.front()),
        [this](const boost::system::error_code& ec, std::size_t) {
          if (impl_->shut) return;
          if (ec) {
            {
              std::lock_guard lock(mutex_);
              connected_ = false;
              if (!goodbye_ && !closing_) {
                v1::Error e;
                e.set_message("the connection to the gateway is lost: " + ec.message());
                goodbye_ = e;
              }
            }
            cv_.notify_all();
            return;
          }
          impl_->writes.pop_front();
          if (!impl_->writes.empty())
            start_write();
          else if (impl_->close_when_written)
            shut_down();
        });
  });
}

v1::ServerMessage Client::request(v1::ClientMessage m) {
  std::uint64_t id;
  {
    std::lock_guard lock(mutex_);
    if (!connected_) {
      throw ClientError(goodbye_ ? "disconnected by the gateway: " + goodbye_->message()
                                 : std::string("not connected to the gateway"));
    }
    id = next_request_id_++;
  }
  m.set_request_id(id);
  write(m);
  std::unique_lock lock(mutex_);
  const bool answered =
      cv_.wait_for(lock, options_.timeout, [&] { return responses_.count(id) || !connected_; });
  auto it = responses_.find(id);
  if (it == responses_.end()) {
    if (!answered) throw ClientError("the gateway did not answer within the timeout");
    throw ClientError(goodbye_ ? "disconnected by the gateway: " + goodbye_->message()
                               : std::string("the connection to the gateway closed"));
  }
  v1::ServerMessage out = std::move(it->second);
  responses_.erase(it);
  return out;
}

v1::ServerMessage Client::expect(v1::ClientMessage m, v1::ServerMessage::BodyCase body) {
  v1::ServerMessage r = request(std::move(m));
  if (r.body_case() == v1::ServerMessage::kError) throw ClientError(r.error());
  if (r.body_case() != body) throw ClientError("the gateway answered with an unexpected message");
  return r;
}

v1::SubmitJobReply Client::submit(const v1::JobSpec& spec) {
  v1::ClientMessage m;
  *m.mutable_submit_job()->mutable_spec() = spec;
  return expect(m, v1::ServerMessage::kSubmitJobReply).submit_job_reply();
}

v1::Job Client::cancel(std::uint64_t job_id) {
  v1::ClientMessage m;
  m.mutable_cancel_job()->set_job_id(job_id);
  return expect(m, v1::ServerMessage::kJob).job();
}

v1::Job Client::get_job(std::uint64_t job_id) {
  v1::ClientMessage m;
  m.mutable_get_job()->set_job_id(job_id);
  return expect(m, v1::ServerMessage::kJob).job();
}

v1::JobList Client::list_jobs(bool include_finished) {
  v1::ClientMessage m;
  m.mutable_list_jobs()->set_include_finished(include_finished);
  return expect(m, v1::ServerMessage::kJobList).job_list();
}

v1::Pose Client::save_pose(const std::string& name) {
  v1::ClientMessage m;
  m.mutable_save_pose()->set_name(name);
  return expect(m, v1::ServerMessage::kPose).pose();
}

v1::PoseList Client::list_poses() {
  v1::ClientMessage m;
  m.mutable_list_poses();
  return expect(m, v1::ServerMessage::kPoseList).pose_list();
}

void Client::delete_pose(const std::string& name) {
  v1::ClientMessage m;
  m.mutable_delete_pose()->set_name(name);
  expect(m, v1::ServerMessage::kAck);
}

void Client::estop(const std::string& reason) {
  v1::ClientMessage m;
  m.mutable_estop()->set_reason(reason);
  expect(m, v1::ServerMessage::kAck);
}

void Client::reset_estop() {
  v1::ClientMessage m;
  m.mutable_reset_estop();
  expect(m, v1::ServerMessage::kAck);
}

void Client::subscribe(std::uint32_t rate_hz) {
  v1::ClientMessage m;
  m.mutable_subscribe()->set_rate_hz(rate_hz);
  expect(m, v1::ServerMessage::kAck);
}

void Client::unsubscribe() {
  v1::ClientMessage m;
  m.mutable_unsubscribe();
  expect(m, v1::ServerMessage::kAck);
}

v1::Pong Client::ping(const std::string& payload) {
  v1::ClientMessage m;
  m.mutable_ping()->set_payload(payload);
  m.mutable_ping()->set_client_time_ns(
      static_cast<std::uint64_t>(std::chrono::duration_cast<std::chrono::nanoseconds>(
                                     std::chrono::steady_clock::now().time_since_epoch())
                                     .count()));
  return expect(m, v1::ServerMessage::kPong).pong();
}

void Client::inject_fault(const v1::InjectFault& fault) {
  v1::ClientMessage m;
  *m.mutable_inject_fault() = fault;
  expect(m, v1::ServerMessage::kAck);
}

v1::Job Client::wait_job(std::uint64_t job_id, Duration timeout) {
  std::unique_lock lock(mutex_);
  const bool done = cv_.wait_for(lock, timeout, [&] {
    auto it = jobs_.find(job_id);
    return (it != jobs_.end() && is_final(it->second.state())) || !connected_;
  });
  auto it = jobs_.find(job_id);
  if (it != jobs_.end() && is_final(it->second.state())) return it->second;
  lock.unlock();
  if (!done) throw ClientError("job " + std::to_string(job_id) + " did not end within the timeout");
  throw ClientError("the connection to the gateway closed before job " + std::to_string(job_id) +
                    " ended");
}

std::vector<v1::JobEvent> Client::job_events() const {
  std::lock_guard lock(mutex_);
  return events_;
}

std::optional<v1::JobEvent> Client::next_job_event(Duration timeout) {
  std::unique_lock lock(mutex_);
  cv_.wait_for(lock, timeout, [&] { return events_taken_ < events_.size() || !connected_; });
  if (events_taken_ < events_.size()) return events_[events_taken_++];
  return std::nullopt;
}

std::optional<v1::Telemetry> Client::latest_telemetry() const {
  std::lock_guard lock(mutex_);
  return latest_;
}

std::optional<v1::Telemetry> Client::next_telemetry(Duration timeout) {
  std::unique_lock lock(mutex_);
  cv_.wait_for(lock, timeout, [&] { return telemetry_count_ > telemetry_taken_ || !connected_; });
  if (telemetry_count_ > telemetry_taken_ && latest_) {
    telemetry_taken_ = telemetry_count_;
    return latest_;
  }
  return std::nullopt;
}

std::vector<v1::Telemetry> Client::telemetry() const {
  std::lock_guard lock(mutex_);
  return {telemetry_.begin(), telemetry_.end()};
}

std::uint64_t Client::telemetry_count() const {
  std::lock_guard lock(mutex_);
  return telemetry_count_;
}

void Client::clear_telemetry() {
  std::lock_guard lock(mutex_);
  telemetry_.clear();
}

void Client::on_telemetry(std::function<void(const v1::Telemetry&)> callback) {
  std::lock_guard lock(mutex_);
  on_telemetry_ = std::move(callback);
}

void Client::on_job_event(std::function<void(const v1::JobEvent&)> callback) {
  std::lock_guard lock(mutex_);
  on_job_event_ = std::move(callback);
}

void Client::pause_reading(bool paused) {
  {
    std::lock_guard lock(mutex_);
    paused_ = paused;
  }
  if (!paused && io_thread_.joinable()) asio::post(impl_->io, [this] { start_read(); });
}

bool Client::connected() const {
  std::lock_guard lock(mutex_);
  return connected_;
}

std::optional<v1::Error> Client::goodbye() const {
  std::lock_guard lock(mutex_);
  return goodbye_;
}

void Client::start_read() {
  Impl& impl = *impl_;
  if (impl.reading || impl.shut) return;
  impl.reading = true;
  impl.with_stream([this](auto& stream) {
    stream.async_read_some(asio::buffer(impl_->buffer),
                           [this](const boost::system::error_code& ec, std::size_t n) {
                             impl_->reading = false;
                             on_read(ec, n);
                           });
  });
}

void Client::on_read(const boost::system::error_code& ec, std::size_t n) {
  if (impl_->shut) return;
  std::string why;
  if (ec) {
    why = ec == asio::error::eof || ec == ssl::error::stream_truncated
              ? "the gateway closed the connection"
              : ec.message();
  }
  std::string_view data(impl_->buffer.data(), ec ? 0 : n);
  while (why.empty() && !data.empty()) {
    const auto st = impl_->decoder.next(data);
    if (st == gateway::WireFrameDecoder::Status::kNeedMore) break;
    if (st != gateway::WireFrameDecoder::Status::kFrame) {
      why = "the gateway sent an invalid frame";
      break;
    }
    v1::ServerMessage m;
    if (!m.ParseFromString(impl_->decoder.body())) continue;
    std::function<void(const v1::Telemetry&)> tcb;
    std::function<void(const v1::JobEvent&)> ecb;
    std::optional<v1::JobEvent> event;
    std::optional<v1::Telemetry> frame;
    {
      std::lock_guard lock(mutex_);
      if (m.request_id() != 0) {
        responses_[m.request_id()] = std::move(m);
      } else if (m.has_job_event()) {
        events_.push_back(m.job_event());
        jobs_[m.job_event().job().job_id()] = m.job_event().job();
        ecb = on_job_event_;
        if (ecb) event = m.job_event();
      } else if (m.has_telemetry()) {
        latest_ = m.telemetry();
        ++telemetry_count_;
        telemetry_.push_back(m.telemetry());
        while (telemetry_.size() > options_.telemetry_buffer) telemetry_.pop_front();
        tcb = on_telemetry_;
        if (tcb) frame = m.telemetry();
      } else if (m.has_goodbye()) {
        goodbye_ = m.goodbye().reason();
      } else if (m.has_error()) {
        goodbye_ = m.error();  // an error about no request (a frame the gateway could not read)
      }
    }
    cv_.notify_all();
    if (ecb) ecb(*event);
    if (tcb) tcb(*frame);
    if (impl_->shut) return;  // a callback closed the client
  }
  if (why.empty()) {
    bool paused;
    {
      std::lock_guard lock(mutex_);
      paused = paused_ && !closing_;
    }
    if (!paused) start_read();  // else pause_reading(false) starts it again
    return;
  }
  {
    std::lock_guard lock(mutex_);
    connected_ = false;
    if (!goodbye_ && !closing_) {
      v1::Error e;
      e.set_message(why);
      goodbye_ = e;
    }
  }
  cv_.notify_all();
}

std::string read_token_file(const std::string& path, const std::string& source) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0)
    throw ClientError(source + " " + path + ": cannot read it: " + std::strerror(errno));
  if (!S_ISREG(st.st_mode)) throw ClientError(source + " " + path + ": not a regular file");
  if ((st.st_mode & 077) != 0) {
    char mode[8];
    std::snprintf(mode, sizeof mode, "%04o", static_cast<unsigned>(st.st_mode & 07777));
    throw ClientError(source + " " + path + " is open to group or others (mode " + mode +
                      "): a token there is not secret. Make it yours alone: chmod 600 " + path);
  }
  std::ifstream in(path);
  std::string token;
  if (!in || !std::getline(in, token))
    throw ClientError(source + " " + path + ": cannot read a line from it");
  if (!token.empty() && token.back() == '\r') token.pop_back();
  if (token.empty())
    throw ClientError(source + " " + path + ": its first line is empty (the token goes there)");
  return token;
}

void apply_credentials(Client::Options& options, const CredentialFlags& flags) {
  const auto env = [](const char* name) -> std::optional<std::string> {
    const char* v = std::getenv(name);
    if (v == nullptr || *v == '\0') return std::nullopt;
    return std::string(v);
  };
  if (flags.token && flags.token_file)
    throw ClientError("--token and --token-file are both given: give one");
  if (flags.token) {
    options.token = *flags.token;
  } else if (flags.token_file) {
    options.token = read_token_file(*flags.token_file, "--token-file");
  } else {
    const auto token = env("BRACCIO_TOKEN");
    const auto file = env("BRACCIO_TOKEN_FILE");
    if (token && file)
      throw ClientError("BRACCIO_TOKEN and BRACCIO_TOKEN_FILE are both set: unset one");
    if (token) options.token = *token;
    if (file) options.token = read_token_file(*file, "BRACCIO_TOKEN_FILE");
  }
  if (flags.ca_file) {
    options.ca_file = *flags.ca_file;
  } else if (const auto ca = env("BRACCIO_CA_FILE")) {
    options.ca_file = *ca;
  }
  if (flags.tls) {
    options.tls = true;
  } else if (const auto tls = env("BRACCIO_TLS")) {
    if (*tls != "0" && *tls != "1")
      throw ClientError("BRACCIO_TLS is '" + *tls + "': expected 1 (speak TLS) or 0");
    options.tls = *tls == "1";
  }
  if (!options.ca_file.empty()) options.tls = true;
}

}  // namespace braccio
