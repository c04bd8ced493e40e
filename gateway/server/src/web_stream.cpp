// The two streams behind WebStream: Beast's tcp_stream, and its ssl_stream over one. Their
// operations are instantiated here once each, for the erased handlers.
#include "braccio/server/web_stream.hpp"

#include <boost/asio/post.hpp>
#include <boost/beast/core/stream_traits.hpp>
#include <boost/beast/ssl.hpp>
#include <boost/beast/websocket/ssl.hpp>
#include <boost/beast/websocket/teardown.hpp>

namespace braccio::gateway {

namespace asio = boost::asio;
namespace beast = boost::beast;

struct WebStream::Impl {
  virtual ~Impl() = default;
  virtual beast::tcp_stream& tcp() noexcept = 0;
  virtual bool is_tls() const noexcept = 0;
  virtual void read_some(std::vector<asio::mutable_buffer> buffers, IoHandler handler) = 0;
  virtual void write_some(std::vector<asio::const_buffer> buffers, IoHandler handler) = 0;
  virtual void handshake(DoneHandler handler) = 0;
  virtual void shutdown(DoneHandler handler) = 0;
  virtual void teardown(beast::role_type role, beast::error_code& ec) = 0;
  virtual void teardown_async(beast::role_type role, DoneHandler handler) = 0;
};

namespace {

// Beast's teardown of each stream, by argument-dependent lookup as its WebSocket stream does.
template <typename Stream>
void teardown_of(beast::role_type role, Stream& stream, beast::error_code& ec) {
  using beast::websocket::teardown;
  teardown(role, stream, ec);
}
template <typename Stream>
void async_teardown_of(beast::role_type role, Stream& stream, DoneHandler handler) {
  using beast::websocket::async_teardown;
  async_teardown(role, stream, std::move(handler));
}

class PlainImpl final : public WebStream::Impl {
 public:
  explicit PlainImpl(asio::ip::tcp::socket socket) : stream_(std::move(socket)) {}
  beast::tcp_stream& tcp() noexcept override { return stream_; }
  bool is_tls() const noexcept override { return false; }
  void read_some(std::vector<asio::mutable_buffer> buffers, IoHandler handler) override {
    stream_.async_read_some(std::move(buffers), std::move(handler));
  }
  void write_some(std::vector<asio::const_buffer> buffers, IoHandler handler) override {
    stream_.async_write_some(std::move(buffers), std::move(handler));
  }
  void handshake(DoneHandler handler) override { done_now(std::move(handler)); }
  void shutdown(DoneHandler handler) override { done_now(std::move(handler)); }
  void teardown(beast::role_type role, beast::error_code& ec) override {
    teardown_of(role, stream_, ec);
  }
  void teardown_async(beast::role_type role, DoneHandler handler) override {
    async_teardown_of(role, stream_, std::move(handler));
  }

 private:
  void done_now(DoneHandler handler) {
    const auto executor = handler.get_executor();
    asio::post(executor, [h = std::move(handler)]() mutable { h(beast::error_code()); });
  }
  beast::tcp_stream stream_;
};

class TlsImpl final : public WebStream::Impl {
 public:
  TlsImpl(asio::ip::tcp::socket socket, asio::ssl::context& context)
      : stream_(beast::tcp_stream(std::move(socket)), context) {}
  beast::tcp_stream& tcp() noexcept override { return beast::get_lowest_layer(stream_); }
  bool is_tls() const noexcept override { return true; }
  void read_some(std::vector<asio::mutable_buffer> buffers, IoHandler handler) override {
    stream_.async_read_some(std::move(buffers), std::move(handler));
  }
  void write_some(std::vector<asio::const_buffer> buffers, IoHandler handler) override {
    stream_.async_write_some(std::move(buffers), std::move(handler));
  }
  void handshake(DoneHandler handler) override {
    stream_.async_handshake(asio::ssl::stream_base::server, std::move(handler));
  }
  void shutdown(DoneHandler handler) override { stream_.async_shutdown(std::move(handler)); }
  void teardown(beast::role_type role, beast::error_code& ec) override {
    teardown_of(role, stream_, ec);
  }
  void teardown_async(beast::role_type role, DoneHandler handler) override {
    async_teardown_of(role, stream_, std::move(handler));
  }

 private:
  beast::ssl_stream<beast::tcp_stream> stream_;
};

}  // namespace

WebStream::WebStream(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
WebStream::WebStream(WebStream&&) noexcept = default;
WebStream& WebStream::operator=(WebStream&&) noexcept = default;
WebStream::~WebStream() = default;

WebStream WebStream::plain(asio::ip::tcp::socket socket) {
  return WebStream(std::make_unique<PlainImpl>(std::move(socket)));
}

WebStream WebStream::tls(asio::ip::tcp::socket socket, asio::ssl::context& context) {
  return WebStream(std::make_unique<TlsImpl>(std::move(socket), context));
}

WebStream::executor_type WebStream::get_executor() noexcept { return impl_->tcp().get_executor(); }
beast::tcp_stream& WebStream::tcp() noexcept { return impl_->tcp(); }
bool WebStream::is_tls() const noexcept { return impl_->is_tls(); }

void WebStream::read_some(std::vector<asio::mutable_buffer> buffers, IoHandler handler) {
  impl_->read_some(std::move(buffers), std::move(handler));
}
void WebStream::write_some(std::vector<asio::const_buffer> buffers, IoHandler handler) {
  impl_->write_some(std::move(buffers), std::move(handler));
}
void WebStream::handshake(DoneHandler handler) { impl_->handshake(std::move(handler)); }
void WebStream::shutdown(DoneHandler handler) { impl_->shutdown(std::move(handler)); }
void WebStream::teardown_async(beast::role_type role, DoneHandler handler) {
  impl_->teardown_async(role, std::move(handler));
}

void teardown(beast::role_type role, WebStream& stream, beast::error_code& ec) {
  stream.impl_->teardown(role, ec);
}

}  // namespace braccio::gateway
