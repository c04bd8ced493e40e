#pragma once
// Which requests the web port serves, decided before any reaches the dispatcher: the Host
// check (every request), the Origin check (the WebSocket upgrade of /api), and the headers
// every response carries. Pure functions of the request's header values, no I/O.
//
// Why: a browser lets any page it shows open a WebSocket to 127.0.0.1 and send it what it
// likes; only the Origin header, which a page cannot forge, says whose page it is. A page
// reached through a DNS name the attacker controls (DNS rebinding) is same-origin with the
// gateway as far as the browser knows; only the Host header, which the browser sets to that
// name, tells it apart. A non-browser client sends no Origin, and is served: it could send
// anything it likes anyway, and the tokens (auth.tokens) are what stop it.
//
// Host: an IP literal (127.0.0.1, [::1], any address of the machine) or `localhost`, at any
// port (neither can be rebound), or an entry of web.allowed_hosts ("name" at any port, or
// "name:port"). Origin: the page's own (this scheme and port, at a loopback spelling, the web
// address or the request's Host's name), or an entry of web.allowed_origins
// ("http://name:port", the scheme's default port left out as browsers do).

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace braccio::gateway {

struct WebAccess {
  bool tls = false;                          // the scheme served: https (wss) or http (ws)
  std::uint16_t port = 0;                    // the port the web port is bound to
  std::string address;                       // web.address
  std::vector<std::string> allowed_hosts;    // web.allowed_hosts, lower case
  std::vector<std::string> allowed_origins;  // web.allowed_origins, lower case
};

/// Why a request with this Host header is not served (empty: it is). `host` is the header's
/// value, `present` whether the request had one (HTTP/1.0 may omit it; 1.1 may not).
std::optional<std::string> refuse_host(const WebAccess& access, std::string_view host, bool present,
                                       unsigned http_version);

/// Why a WebSocket upgrade with this Origin header is not served (empty: it is). `host` is
/// the request's Host, already accepted by refuse_host.
std::optional<std::string> refuse_origin(const WebAccess& access, std::string_view origin,
                                         bool present, std::string_view host);

/// A web.allowed_hosts entry ("name" or "name:port", a name or an IP literal, [v6] in
/// brackets) in lower case, or empty with `error` saying what is wrong.
std::string normalized_allowed_host(std::string_view entry, std::string& error);
/// A web.allowed_origins entry ("http://name:port" or "https://name[:port]", no path) in
/// lower case, or empty with `error` saying what is wrong.
std::string normalized_allowed_origin(std::string_view entry, std::string& error);

/// The headers on every response of the web port, as (name, value): the page may load its
/// own scripts, styles and WebSocket only, may not be framed by another site, and gives no
/// referrer away.
struct WebHeader {
  std::string_view name;
  std::string_view value;
};
inline constexpr WebHeader kWebSecurityHeaders[] = {
    {"Content-Security-Policy",
     "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
     "connect-src 'self'; object-src 'none'; base-uri 'none'; form-action 'none'; "
     "frame-ancestors 'none'"},
    {"X-Frame-Options", "DENY"},
    {"X-Content-Type-Options", "nosniff"},
    {"Referrer-Policy", "no-referrer"},
    {"Cross-Origin-Opener-Policy", "same-origin"},
    {"Cross-Origin-Resource-Policy", "same-origin"},
};

}  // namespace braccio::gateway
