#pragma once
// The web port's byte stream, plain TCP or TLS, behind one type: Beast's HTTP and WebSocket
// templates are compiled once, over WebStream, instead of once per stream (they were the
// build's two longest translation units, 32 s and 57 s at -O2; the TLS one alone was the
// demo's critical path). What differs sits behind a virtual call per read or write: the TLS
// handshake and close_notify, and the WebSocket teardown.
//
// A WebStream is an AsyncReadStream and an AsyncWriteStream. Each operation's handler is moved
// into a heap-held ErasedHandler that keeps the handler's associated executor, so completions
// run where Beast's composed operations (and the coroutines awaiting them) expect. A read or
// write passes at most kMaxBuffers buffers down: a stream's read_some and write_some may
// transfer fewer bytes than asked, so the composed operations simply go on.

// <utility> first, in its own block so that clang-format keeps it there: Asio 1.74's
// awaitable.hpp uses std::exchange without including it.
#include <utility>

#include <boost/asio/any_io_executor.hpp>
#include <boost/asio/associated_executor.hpp>
#include <boost/asio/async_result.hpp>
#include <boost/asio/buffer.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/ssl/context.hpp>
#include <boost/beast/core/error.hpp>
#include <boost/beast/core/role.hpp>
#include <boost/beast/core/tcp_stream.hpp>
#include <cstddef>
#include <memory>
#include <vector>

namespace braccio::gateway {

/// A move-only completion handler of signature void(Args...), holding the wrapped handler's
/// associated executor.
template <typename... Args>
class ErasedHandler {
 public:
  using executor_type = boost::asio::any_io_executor;

  template <typename Handler>
  ErasedHandler(Handler&& handler, const executor_type& fallback)
      : executor_(boost::asio::get_associated_executor(handler, fallback)),
        held_(std::make_unique<Held<std::decay_t<Handler>>>(std::forward<Handler>(handler))) {}

  executor_type get_executor() const noexcept { return executor_; }

  void operator()(Args... args) {
    std::unique_ptr<Base> held = std::move(held_);  // once
    held->call(std::forward<Args>(args)...);
  }

 private:
  struct Base {
    virtual ~Base() = default;
    virtual void call(Args... args) = 0;
  };
  template <typename Handler>
  struct Held final : Base {
    explicit Held(Handler&& h) : handler(std::move(h)) {}
    void call(Args... args) override { std::move(handler)(std::forward<Args>(args)...); }
    Handler handler;
  };

  executor_type executor_;
  std::unique_ptr<Base> held_;
};

using IoHandler = ErasedHandler<boost::beast::error_code, std::size_t>;
using DoneHandler = ErasedHandler<boost::beast::error_code>;

class WebStream {
 public:
  using executor_type = boost::asio::any_io_executor;
  static constexpr std::size_t kMaxBuffers = 8;

  /// The connection as it was accepted.
  static WebStream plain(boost::asio::ip::tcp::socket socket);
  /// TLS as the server, with `context`'s certificate (it must outlive the stream).
  static WebStream tls(boost::asio::ip::tcp::socket socket, boost::asio::ssl::context& context);

  WebStream(WebStream&&) noexcept;
  WebStream& operator=(WebStream&&) noexcept;
  ~WebStream();

  executor_type get_executor() noexcept;
  /// The TCP stream under it all: its timeouts and its socket.
  boost::beast::tcp_stream& tcp() noexcept;
  bool is_tls() const noexcept;

  template <typename MutableBuffers, typename Handler>
  auto async_read_some(const MutableBuffers& buffers, Handler&& handler) {
    return boost::asio::async_initiate<Handler, void(boost::beast::error_code, std::size_t)>(
        [this](auto h, const MutableBuffers& b) {
          read_some(first_buffers<boost::asio::mutable_buffer>(b),
                    IoHandler(std::move(h), get_executor()));
        },
        handler, buffers);
  }

  template <typename ConstBuffers, typename Handler>
  auto async_write_some(const ConstBuffers& buffers, Handler&& handler) {
    return boost::asio::async_initiate<Handler, void(boost::beast::error_code, std::size_t)>(
        [this](auto h, const ConstBuffers& b) {
          write_some(first_buffers<boost::asio::const_buffer>(b),
                     IoHandler(std::move(h), get_executor()));
        },
        handler, buffers);
  }

  /// The TLS handshake as the server; at once for a plain stream.
  template <typename Handler>
  auto async_handshake(Handler&& handler) {
    return boost::asio::async_initiate<Handler, void(boost::beast::error_code)>(
        [this](auto h) { handshake(DoneHandler(std::move(h), get_executor())); }, handler);
  }

  /// TLS's close_notify; at once for a plain stream.
  template <typename Handler>
  auto async_shutdown(Handler&& handler) {
    return boost::asio::async_initiate<Handler, void(boost::beast::error_code)>(
        [this](auto h) { shutdown(DoneHandler(std::move(h), get_executor())); }, handler);
  }

  // What Beast's WebSocket stream calls as it closes (found by argument-dependent lookup).
  friend void teardown(boost::beast::role_type role, WebStream& stream,
                       boost::beast::error_code& ec);
  template <typename Handler>
  friend void async_teardown(boost::beast::role_type role, WebStream& stream, Handler&& handler) {
    stream.teardown_async(role, DoneHandler(std::forward<Handler>(handler), stream.get_executor()));
  }

  /// What Beast's timeouts call to end a stream: the TCP connection goes.
  friend void beast_close_socket(WebStream& stream) { stream.tcp().close(); }

  struct Impl;

 private:
  explicit WebStream(std::unique_ptr<Impl> impl);

  template <typename Buffer, typename Buffers>
  static std::vector<Buffer> first_buffers(const Buffers& buffers) {
    std::vector<Buffer> out;
    for (auto it = boost::asio::buffer_sequence_begin(buffers);
         it != boost::asio::buffer_sequence_end(buffers) && out.size() < kMaxBuffers; ++it) {
      const Buffer b(*it);
      if (b.size() > 0) out.push_back(b);
    }
    return out;
  }

  void read_some(std::vector<boost::asio::mutable_buffer> buffers, IoHandler handler);
  void write_some(std::vector<boost::asio::const_buffer> buffers, IoHandler handler);
  void handshake(DoneHandler handler);
  void shutdown(DoneHandler handler);
  void teardown_async(boost::beast::role_type role, DoneHandler handler);

  std::unique_ptr<Impl> impl_;
};

}  // namespace braccio::gateway
