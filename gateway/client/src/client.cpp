#include "braccio/client/client.hpp"

#include <array>
#include <boost/asio.hpp>
#include <utility>  // before Asio: 1.74's awaitable.hpp uses std::exchange without it

#include "braccio/api/wire_frame.hpp"

namespace braccio {

namespace asio = boost::asio;
using asio::ip::tcp;

struct Client::Impl {
  asio::io_context io;
  tcp::socket socket{io};
};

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
  c->impl_ = std::make_unique<Impl>();
  const std::string where = options.host + ":" + std::to_string(options.port);
  try {
    tcp::resolver resolver(c->impl_->io);
    asio::connect(c->impl_->socket, resolver.resolve(options.host, std::to_string(options.port)));
    c->impl_->socket.set_option(tcp::no_delay(true));
  } catch (const boost::system::system_error& e) {
    throw ClientError("no gateway at " + where + ": " + e.code().message() +
                      " (start one with: braccio-gateway --config assets/config/twin.yaml)");
  }
  c->connected_ = true;
  c->reader_ = std::thread([p = c.get()] { p->reader_loop(); });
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
    if (closing_) {
      if (reader_.joinable() && reader_.get_id() != std::this_thread::get_id()) reader_.join();
      return;
    }
    closing_ = true;
    paused_ = false;
  }
  cv_.notify_all();
  if (impl_) {
    boost::system::error_code ec;
    impl_->socket.shutdown(tcp::socket::shutdown_both, ec);
  }
  if (reader_.joinable() && reader_.get_id() != std::this_thread::get_id()) reader_.join();
  if (impl_) {
    boost::system::error_code ec;
    impl_->socket.close(ec);
  }
}

void Client::write(const v1::ClientMessage& m) {
  const std::string frame = gateway::encode_wire_frame(m);
  std::lock_guard lock(write_mutex_);
  boost::system::error_code ec;
  asio::write(impl_->socket, asio::buffer(frame), ec);
  if (ec) throw ClientError("the connection to the gateway is lost: " + ec.message());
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
  cv_.notify_all();
}

bool Client::connected() const {
  std::lock_guard lock(mutex_);
  return connected_;
}

std::optional<v1::Error> Client::goodbye() const {
  std::lock_guard lock(mutex_);
  return goodbye_;
}

void Client::reader_loop() {
  gateway::WireFrameDecoder decoder(64u << 20);
  std::array<char, 65536> buffer;
  std::string why;
  while (true) {
    {
      std::unique_lock lock(mutex_);
      cv_.wait(lock, [&] { return !paused_ || closing_; });
      if (closing_) break;
    }
    boost::system::error_code ec;
    const std::size_t n = impl_->socket.read_some(asio::buffer(buffer), ec);
    if (ec) {
      why = ec == asio::error::eof ? "the gateway closed the connection" : ec.message();
      break;
    }
    std::string_view data(buffer.data(), n);
    bool bad = false;
    while (!data.empty()) {
      const auto st = decoder.next(data);
      if (st == gateway::WireFrameDecoder::Status::kNeedMore) break;
      if (st != gateway::WireFrameDecoder::Status::kFrame) {
        why = "the gateway sent an invalid frame";
        bad = true;
        break;
      }
      v1::ServerMessage m;
      if (!m.ParseFromString(decoder.body())) continue;
      std::function<void(const v1::Telemetry&)> tcb;
      std::function<void(const v1::JobEvent&)> ecb;
      {
        std::lock_guard lock(mutex_);
        if (m.request_id() != 0) {
          responses_[m.request_id()] = std::move(m);
        } else if (m.has_job_event()) {
          events_.push_back(m.job_event());
          jobs_[m.job_event().job().job_id()] = m.job_event().job();
          ecb = on_job_event_;
        } else if (m.has_telemetry()) {
          latest_ = m.telemetry();
          ++telemetry_count_;
          telemetry_.push_back(m.telemetry());
          while (telemetry_.size() > options_.telemetry_buffer) telemetry_.pop_front();
          tcb = on_telemetry_;
        } else if (m.has_goodbye()) {
          goodbye_ = m.goodbye().reason();
        } else if (m.has_error()) {
          goodbye_ = m.error();  // an error about no request (a frame the gateway could not read)
        }
      }
      cv_.notify_all();
      if (ecb) ecb(events_.back());
      if (tcb) tcb(*latest_);
    }
    if (bad) break;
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

}  // namespace braccio
