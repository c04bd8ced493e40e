#include "braccio/server/tcp_session.hpp"

#include <spdlog/spdlog.h>

#include <array>
#include <chrono>
#include <string_view>

#include "braccio/api/error.hpp"
#include "braccio/api/wire_frame.hpp"

namespace braccio::gateway {

namespace asio = boost::asio;
using asio::ip::tcp;

TcpSession::TcpSession(tcp::socket socket, RequestHandler& handler, std::uint64_t id, Limits limits,
                       asio::ssl::context* tls, const std::shared_ptr<MemoryBudget>& budget)
    : SessionPeer(socket, handler, id, limits, budget, "session"),
      socket_(std::move(socket)),
      deadline_(socket_.get_executor()),
      tls_watch_(socket_.get_executor()) {
  boost::system::error_code ec;
  // Synchronous writes (telemetry from the rate tick) must never block the io thread; the
  // asynchronous reads and writes are not affected by this.
  socket_.non_blocking(true, ec);
  if (tls) tls_ = std::make_unique<asio::ssl::stream<tcp::socket&>>(socket_, *tls);
}

void TcpSession::start() {
  hello_by_ = std::chrono::steady_clock::now() + steady_seconds(limits_.hello_timeout_s);
  update_deadline(false);
  auto self = shared_from_this();
  asio::co_spawn(
      socket_.get_executor(), [self] { return self->reader(); }, asio::detached);
  // Over TLS the writer starts once the handshake is done (in the reader).
  if (!tls_) {
    asio::co_spawn(
        socket_.get_executor(), [self] { return self->writer(); }, asio::detached);
  }
}

void TcpSession::update_deadline(bool mid_frame) {
  using clock = std::chrono::steady_clock;
  mid_frame_ = mid_frame;
  const Deadline want = !welcomed_                 ? Deadline::kHello
                        : mid_frame || mid_record_ ? Deadline::kFrame
                                                   : Deadline::kNone;
  if (want == deadline_kind_) return;  // the usual case: no timer work per read
  deadline_kind_ = want;
  if (want == Deadline::kNone) {
    deadline_.cancel();
    return;
  }
  deadline_.expires_at(want == Deadline::kHello
                           ? hello_by_
                           : clock::now() + steady_seconds(limits_.frame_timeout_s));
  auto self = shared_from_this();
  deadline_.async_wait([self, want](boost::system::error_code ec) {
    if (!ec && self->deadline_kind_ == want) self->on_deadline();
  });
}

void TcpSession::watch_tls_record() {
  if (closed_ || closing_) return;
  if (SSL_has_pending(tls_->native_handle()) == 1 && !mid_record_) {
    mid_record_ = true;
    update_deadline(mid_frame_);
  }
  auto self = shared_from_this();
  tls_watch_.expires_after(steady_seconds(limits_.frame_timeout_s / 4));
  tls_watch_.async_wait([self](boost::system::error_code ec) {
    if (!ec) self->watch_tls_record();
  });
}

void TcpSession::on_deadline() {
  if (closed_ || closing_) return;
  const bool hello = deadline_kind_ == Deadline::kHello;
  spdlog::info("session {} ({}): {}, closing", id_, name_,
               hello                        ? "no Hello in time"
               : mid_record_ && !mid_frame_ ? "a TLS record left half-sent"
                                            : "a frame left half-sent");
  goodbye(hello ? make_error(v1::HELLO_REQUIRED,
                             "no Hello within " + std::to_string(limits_.hello_timeout_s) +
                                 " s of connecting (limits.hello_timeout_s): the connection is "
                                 "closed")
                : make_error(v1::MALFORMED_FRAME,
                             "a wire frame was left half-sent for " +
                                 std::to_string(limits_.frame_timeout_s) +
                                 " s (limits.frame_timeout_s): the connection is closed"));
}

void TcpSession::push_telemetry(const WireFrame& frame) {
  if (closed_ || closing_) return;
  if (!tls_ && !writing_ && outbound_.empty() && !partial_) {
    boost::system::error_code ec;
    const std::size_t n = socket_.write_some(asio::buffer(*frame), ec);
    if (!ec && n == frame->size()) return;
    if (ec && ec != asio::error::would_block && ec != asio::error::try_again) {
      spdlog::debug("session {} ({}): write: {}", id_, name_, ec.message());
      close();
      return;
    }
    if (!ec && n > 0) {  // the socket took part of it: finish that first
      partial_ = frame;
      partial_offset_ = n;
      signal_.cancel_one();
      return;
    }
  }
  queue_telemetry(frame);
}

void TcpSession::close_connection() {
  boost::system::error_code ec;
  socket_.shutdown(tcp::socket::shutdown_both, ec);
  socket_.close(ec);
  deadline_kind_ = Deadline::kNone;
  deadline_.cancel();
  tls_watch_.cancel();
}

// g++ 12 reports Asio's coroutine frame allocator (unsized new, sized delete) as mismatched
// once the reader is inlined this way: a known false positive (GCC PR middle-end/109224).
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
#endif
asio::awaitable<bool> TcpSession::handshake() {
  // A TLS connection opens with a handshake record (content type 22); anything else is a
  // client speaking plain wire frames, told so in plain text rather than left to time out.
  std::array<unsigned char, 1> first{};
  boost::system::error_code ec;
  co_await socket_.async_receive(asio::buffer(first), tcp::socket::message_peek,
                                 asio::redirect_error(asio::use_awaitable, ec));
  if (!ec && first[0] != 22) {
    spdlog::info("session {} ({}): not TLS, closing", id_, name_);
    v1::ServerMessage m;
    *m.mutable_goodbye()->mutable_reason() =
        make_error(v1::MALFORMED_FRAME,
                   "this port speaks TLS (listen.tls): connect with a TLS client that verifies "
                   "the gateway's certificate; the connection is closed");
    const WireFrame frame = wire_frame_of(m);
    co_await asio::async_write(socket_, asio::buffer(*frame),
                               asio::redirect_error(asio::use_awaitable, ec));
    // Closing with the client's bytes unread (its Hello) resets the connection, and the reset
    // can overtake the Goodbye: end our side, then read what it sent until it closes (within
    // the grace, at most 64 KiB) before closing.
    socket_.shutdown(tcp::socket::shutdown_send, ec);
    auto self = shared_from_this();
    grace_.expires_after(steady_seconds(limits_.slow_client_grace_s));
    grace_.async_wait([self](boost::system::error_code wait_ec) {
      if (!wait_ec) self->close();
    });
    std::array<char, 4096> discard{};
    for (std::size_t drained = 0; !ec && !closed_ && drained < (64u << 10);) {
      drained += co_await socket_.async_read_some(asio::buffer(discard),
                                                  asio::redirect_error(asio::use_awaitable, ec));
    }
    close();
    co_return false;
  }
  if (!ec) {
    co_await tls_->async_handshake(asio::ssl::stream_base::server,
                                   asio::redirect_error(asio::use_awaitable, ec));
  }
  if (ec) {
    if (!closed_) spdlog::info("session {} ({}): TLS handshake: {}", id_, name_, ec.message());
    close();
    co_return false;
  }
  auto self = shared_from_this();
  asio::co_spawn(
      socket_.get_executor(), [self] { return self->writer(); }, asio::detached);
  watch_tls_record();
  co_return true;
}

asio::awaitable<void> TcpSession::reader() {
  auto self = shared_from_this();
  std::array<char, 16384> buffer;
  WireFrameDecoder decoder(limits_.max_frame_bytes);
  if (tls_ && !co_await handshake()) co_return;
  try {
    while (!closed_) {
      const std::size_t n =
          tls_ ? co_await tls_->async_read_some(asio::buffer(buffer), asio::use_awaitable)
               : co_await socket_.async_read_some(asio::buffer(buffer), asio::use_awaitable);
      std::string_view data(buffer.data(), n);
      mid_record_ = false;  // a record ended: its plaintext is here
      while (!data.empty() && !closed_ && !closing_) {
        const WireFrameDecoder::Status st = decoder.next(data);
        if (st == WireFrameDecoder::Status::kNeedMore) {
          update_deadline(decoder.mid_frame());
          if (account_) account_->set_input(decoder.held_bytes());
          break;
        }
        if (st == WireFrameDecoder::Status::kFrame) {
          v1::ClientMessage m;
          if (!m.ParseFromString(decoder.body())) {
            spdlog::info("session {} ({}): malformed frame of {} bytes", id_, name_,
                         decoder.body().size());
            v1::ServerMessage out;
            *out.mutable_error() =
                make_error(v1::MALFORMED_FRAME,
                           "a frame of " + std::to_string(decoder.body().size()) +
                               " bytes is not a braccio.v1.ClientMessage; it was ignored");
            reply(out);
            continue;
          }
          if (!handle_request(m)) co_return;
          update_deadline(decoder.mid_frame());
          decoder.trim();
          if (account_) account_->set_input(decoder.held_bytes());
          continue;
        }
        const bool too_large = st == WireFrameDecoder::Status::kTooLarge;
        spdlog::info("session {} ({}): {}, closing", id_, name_,
                     too_large ? "oversized length prefix" : "invalid length prefix");
        goodbye(make_error(
            v1::FRAME_TOO_LARGE,
            too_large ? "a frame announces " + std::to_string(decoder.announced_length()) +
                            " bytes, more than the limit of " +
                            std::to_string(decoder.max_frame_bytes()) + "; the connection is closed"
                      : std::string("a length prefix is longer than 5 bytes (not a 32-bit "
                                    "varint); the connection is closed")));
        co_return;
      }
    }
  } catch (const boost::system::system_error& e) {
    if (e.code() != asio::error::operation_aborted && e.code() != asio::error::eof) {
      spdlog::debug("session {} ({}): read: {}", id_, name_, e.code().message());
    }
  } catch (const std::exception& e) {
    spdlog::error("session {} ({}): closed: {}", id_, name_, e.what());
  }
  if (!closing_) close();
}

#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif

asio::awaitable<void> TcpSession::writer() {
  auto self = shared_from_this();
  std::vector<WireFrame> batch;
  std::vector<asio::const_buffer> buffers;
  try {
    while (!closed_) {
      if (outbound_.empty() && !partial_) {
        if (closing_) {
          close();
          break;
        }
        boost::system::error_code ec;
        co_await signal_.async_wait(asio::redirect_error(asio::use_awaitable, ec));
        continue;
      }
      batch.clear();
      buffers.clear();
      if (partial_) {
        buffers.emplace_back(asio::buffer(*partial_) + partial_offset_);
        batch.push_back(std::move(partial_));
        partial_.reset();
      }
      const std::size_t first = batch.size();
      // Up to 256 frames or 256 KiB in one write: what is in flight stays bounded too.
      std::size_t batch_bytes = 0;
      while (outbound_.has_events() && batch.size() < 256 && batch_bytes < (256u << 10)) {
        batch.push_back(outbound_.pop_event());
        batch_bytes += batch.back()->size();
      }
      if (outbound_.has_telemetry()) batch.push_back(outbound_.pop_telemetry());
      std::size_t in_flight = 0;
      for (std::size_t i = first; i < batch.size(); ++i) {
        buffers.emplace_back(asio::buffer(*batch[i]));
        in_flight += batch[i]->size();
      }
      begin_write(in_flight, "client");
      if (tls_)
        co_await asio::async_write(*tls_, buffers, asio::use_awaitable);
      else
        co_await asio::async_write(socket_, buffers, asio::use_awaitable);
      batch.clear();
      end_write();
    }
  } catch (const boost::system::system_error& e) {
    writing_ = false;
    if (e.code() != asio::error::operation_aborted) {
      spdlog::debug("session {} ({}): write: {}", id_, name_, e.code().message());
    }
    close();
  } catch (const std::exception& e) {
    writing_ = false;
    spdlog::error("session {} ({}): closed: {}", id_, name_, e.what());
    close();
  }
}

}  // namespace braccio::gateway
