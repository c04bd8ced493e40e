#include "braccio/server/session_peer.hpp"

#include <spdlog/spdlog.h>

#include "braccio/api/error.hpp"

namespace braccio::gateway {

using boost::asio::ip::tcp;

SessionPeer::SessionPeer(tcp::socket& socket, RequestHandler& handler, std::uint64_t id,
                         Limits limits, const std::shared_ptr<MemoryBudget>& budget,
                         const char* kind)
    : handler_(handler),
      id_(id),
      limits_(limits),
      kind_(kind),
      signal_(socket.get_executor()),
      grace_(socket.get_executor()),
      write_stall_(socket.get_executor()),
      account_(budget ? budget->open([this](const v1::Error& e) { shed(e); }) : nullptr),
      outbound_({limits.max_pending_events, limits.max_pending_bytes}) {
  outbound_.set_account(account_.get());
  signal_.expires_at(std::chrono::steady_clock::time_point::max());
  boost::system::error_code ec;
  const auto ep = socket.remote_endpoint(ec);
  address_ = ec ? std::string("?") : ep.address().to_string() + ":" + std::to_string(ep.port());
  name_ = address_;
  socket.set_option(tcp::no_delay(true), ec);
}

void SessionPeer::set_welcomed(const std::string& client_name) {
  welcomed_ = true;
  name_ = client_name.empty() ? address_ : client_name;
}

void SessionPeer::send(WireFrame frame) {
  if (closed_ || closing_) return;
  if (!outbound_.push(std::move(frame))) {
    spdlog::warn("{} {} ({}): {} messages ({} bytes) unread, disconnecting (slow consumer)", kind_,
                 id_, name_, outbound_.event_count(), outbound_.event_bytes());
    outbound_.clear_events();
    goodbye(outbound_.slow_consumer_error());
    return;
  }
  signal_.cancel_one();
}

bool SessionPeer::handle_request(const v1::ClientMessage& m) {
  try {
    handler_.handle(*this, m);
    return true;
  } catch (const std::exception& e) {
    // A bug (or std::bad_alloc): say so, end this session alone, keep the gateway.
    spdlog::error("{} {} ({}): request {} failed: {}", kind_, id_, name_, m.request_id(), e.what());
    const v1::Error internal =
        make_error(v1::INTERNAL, std::string("the gateway failed on this request (") + e.what() +
                                     "): the session is closed; please report it");
    v1::ServerMessage out;
    out.set_request_id(m.request_id());
    *out.mutable_error() = internal;
    send(wire_frame_of(out));
    goodbye(internal);
    return false;
  }
}

void SessionPeer::shed(const v1::Error& reason) {
  if (closed_ || closing_) return;
  spdlog::warn("{} {} ({}): shed by the gateway's memory budget", kind_, id_, name_);
  outbound_.clear_events();
  // A write in flight to a client that reads nothing would hold the Goodbye, and the memory
  // in flight, until the grace ends: its memory goes now.
  if (writing_) {
    close();
    return;
  }
  goodbye(reason);
}

void SessionPeer::queue_goodbye(const v1::Error& reason) {
  if (closed_ || closing_) return;
  v1::ServerMessage m;
  *m.mutable_goodbye()->mutable_reason() = reason;
  outbound_.push_last(wire_frame_of(m));
  closing_ = true;
  signal_.cancel_one();
  grace_.expires_after(steady_seconds(limits_.slow_client_grace_s));
  grace_.async_wait([self = shared_peer()](boost::system::error_code ec) {
    if (!ec) self->close();
  });
}

void SessionPeer::begin_write(std::size_t bytes, const char* reader) {
  outbound_.set_in_flight(bytes);
  writing_ = true;
  write_stall_.expires_after(steady_seconds(limits_.unread_timeout_s));
  write_stall_.async_wait([self = shared_peer(), reader](boost::system::error_code ec) {
    if (ec || self->closed_) return;
    spdlog::info(
        "{} {} ({}): the {} read nothing for {} s while output waited "
        "(limits.unread_timeout_s), closing",
        self->kind_, self->id_, self->name_, reader, self->limits_.unread_timeout_s);
    self->close();
  });
}

void SessionPeer::end_write() {
  write_stall_.cancel();
  writing_ = false;
  outbound_.set_in_flight(0);
}

void SessionPeer::close() {
  if (closed_) return;
  closed_ = true;
  close_connection();
  signal_.cancel();
  grace_.cancel();
  write_stall_.cancel();
  handler_.closed(*this);
}

}  // namespace braccio::gateway
