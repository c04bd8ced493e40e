// The web port's HTTP: HttpSession, Beast's HTTP over a WebStream, the TLS handshake first.
#include "braccio/server/web_session.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <array>
#include <optional>

#include "braccio/api/error.hpp"

namespace braccio::gateway {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using asio::ip::tcp;

// g++ 12 reports Asio's coroutine frame allocator (unsized new, sized delete) as mismatched
// (GCC PR middle-end/109224), as in tcp_session.cpp.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
#endif

// --- HttpSession

HttpSession::HttpSession(WebStream stream, Options options, Upgrade upgrade)
    : stream_(std::move(stream)), options_(std::move(options)), upgrade_(std::move(upgrade)) {
  options_.access.tls = stream_.is_tls();
}

void HttpSession::start() {
  auto self = shared_from_this();
  asio::co_spawn(
      stream_.get_executor(), [self] { return self->run(); }, asio::detached);
}

namespace {

template <typename Body>
void add_security_headers(http::response<Body>& res) {
  for (const WebHeader& h : kWebSecurityHeaders)
    res.set(beast::string_view(h.name.data(), h.name.size()),
            beast::string_view(h.value.data(), h.value.size()));
}

std::string_view view_of(beast::string_view s) { return {s.data(), s.size()}; }

http::response<http::string_body> text_response(const HttpRequest& request, http::status status,
                                                std::string text) {
  http::response<http::string_body> res(status, request.version());
  add_security_headers(res);
  res.set(http::field::content_type, "text/plain; charset=utf-8");
  res.keep_alive(request.keep_alive());
  res.body() = std::move(text) + "\n";
  res.prepare_payload();
  return res;
}

}  // namespace

http::response<http::string_body> HttpSession::monitoring_response(const HttpRequest& request,
                                                                   std::string_view path) {
  if (!options_.tokens.empty()) {
    const auto authorization = request.find(http::field::authorization);
    const std::string_view given =
        authorization != request.end() ? view_of(authorization->value()) : std::string_view();
    constexpr std::string_view kBearer = "Bearer ";
    if (given.substr(0, kBearer.size()) != kBearer ||
        find_token(options_.tokens, given.substr(kBearer.size())) == nullptr) {
      spdlog::warn("web: refused {} to {}: {}", std::string(path), peer_address(),
                   given.empty() ? "no token" : "not a token of auth.tokens");
      auto res = text_response(request, http::status::unauthorized,
                               std::string(path) +
                                   " needs a token of auth.tokens (any role): Authorization: "
                                   "Bearer TOKEN");
      res.set(http::field::www_authenticate, "Bearer realm=\"braccio\"");
      return res;
    }
  }
  const GatewayMetrics m = options_.metrics();
  if (path == "/healthz") {
    const GatewayHealth h = health_of(m);
    return text_response(request, h.ok ? http::status::ok : http::status::service_unavailable,
                         h.ok ? "ok" : h.reason);
  }
  auto res = text_response(request, http::status::ok, prometheus_text(m));
  res.body().pop_back();  // the exposition ends its last line itself
  res.set(http::field::content_type, "text/plain; version=0.0.4; charset=utf-8");
  res.prepare_payload();
  return res;
}

std::string HttpSession::peer_address() {
  boost::system::error_code ec;
  const auto ep = stream_.tcp().socket().remote_endpoint(ec);
  return ec ? std::string("?") : ep.address().to_string() + ":" + std::to_string(ep.port());
}

asio::awaitable<void> HttpSession::run() {
  auto self = shared_from_this();
  beast::flat_buffer buffer;
  try {
    if (stream_.is_tls()) {
      stream_.tcp().expires_after(steady_seconds(options_.request_timeout_s));
      co_await stream_.async_handshake(asio::use_awaitable);
    }
    for (;;) {
      stream_.tcp().expires_after(steady_seconds(options_.request_timeout_s));
      http::request_parser<http::string_body> parser;
      parser.header_limit(16 << 10);
      parser.body_limit(64 << 10);  // a GET has none; an upgrade neither
      co_await http::async_read(stream_, buffer, parser, asio::use_awaitable);
      HttpRequest request = parser.release();
      const std::string_view target(request.target().data(), request.target().size());
      const std::string_view path = target.substr(0, target.find_first_of("?#"));
      const auto host_field = request.find(http::field::host);
      const bool has_host = host_field != request.end();
      const std::string_view host = has_host ? view_of(host_field->value()) : std::string_view();
      std::optional<std::string> refused =
          refuse_host(options_.access, host, has_host, request.version());
      std::optional<http::response<http::string_body>> text;
      std::optional<http::response<http::file_body>> file;
      if (refused) {
        spdlog::warn("web: refused {} {} from {}: {}", view_of(request.method_string()),
                     std::string(path), peer_address(), *refused);
        text = text_response(
            request, has_host ? http::status::misdirected_request : http::status::bad_request,
            *refused);
      } else if (websocket::is_upgrade(request) && path == kWebSocketTarget) {
        const auto origin = request.find(http::field::origin);
        refused =
            refuse_origin(options_.access, origin != request.end() ? view_of(origin->value()) : "",
                          origin != request.end(), host);
        if (!refused) {
          upgrade_(std::move(stream_), std::move(request));
          co_return;
        }
        spdlog::warn("web: refused the WebSocket API to {}: {}", peer_address(), *refused);
        text = text_response(request, http::status::forbidden, *refused);
      } else if (request.method() != http::verb::get) {
        text = text_response(request, http::status::method_not_allowed,
                             "only GET is served here (and a WebSocket upgrade of /api)");
        text->set(http::field::allow, "GET");
      } else if (path == kWebSocketTarget) {
        text = text_response(request, http::status::upgrade_required,
                             "/api is the WebSocket API: open it with a WebSocket client");
      } else if ((path == "/metrics" || path == "/healthz") && options_.metrics) {
        text = monitoring_response(request, path);
      } else {
        const StaticLookup found =
            path == "/arm.urdf" ? lookup_static_file(options_.arm_urdf.parent_path(),
                                                     "/" + options_.arm_urdf.filename().string())
                                : lookup_static_file(options_.root, target);
        beast::error_code ec;
        http::file_body::value_type body;
        if (found.status == http::status::ok)
          body.open(found.file.c_str(), beast::file_mode::scan, ec);
        if (found.status != http::status::ok) {
          text = text_response(request, found.status, found.error);
        } else if (ec) {
          text = text_response(request, http::status::not_found,
                               std::string(path) + ": cannot be read (" + ec.message() + ")");
        } else {
          file.emplace(std::piecewise_construct, std::make_tuple(std::move(body)),
                       std::make_tuple(http::status::ok, request.version()));
          file->set(http::field::content_type,
                    beast::string_view(found.content_type.data(), found.content_type.size()));
          file->keep_alive(request.keep_alive());
          add_security_headers(*file);
          file->prepare_payload();
        }
      }
      const bool keep_alive = text ? text->keep_alive() : file->keep_alive();
      if (text)
        co_await http::async_write(stream_, *text, asio::use_awaitable);
      else
        co_await http::async_write(stream_, *file, asio::use_awaitable);
      if (!keep_alive) break;
    }
  } catch (const boost::system::system_error& e) {
    if (e.code() != http::error::end_of_stream && e.code() != asio::error::operation_aborted &&
        e.code() != beast::error::timeout) {
      spdlog::debug("http: {}", e.code().message());
    }
  }
  beast::error_code ec;
  stream_.tcp().socket().shutdown(tcp::socket::shutdown_send, ec);
}

#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif

}  // namespace braccio::gateway
