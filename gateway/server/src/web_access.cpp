#include "braccio/server/web_access.hpp"

#include <algorithm>
#include <boost/asio/ip/address.hpp>
#include <cctype>

namespace braccio::gateway {
namespace {

std::string lower(std::string_view s) {
  std::string out(s);
  std::transform(out.begin(), out.end(), out.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return out;
}

// "name", "name:port", "[v6]" or "[v6]:port": the name (brackets kept) and the port, if any.
struct HostPort {
  std::string name;
  std::optional<std::uint16_t> port;
};

std::optional<std::uint16_t> parse_port(std::string_view digits) {
  if (digits.empty() || digits.size() > 5) return std::nullopt;
  unsigned value = 0;
  for (const char c : digits) {
    if (c < '0' || c > '9') return std::nullopt;
    value = value * 10 + static_cast<unsigned>(c - '0');
  }
  if (value == 0 || value > 65535) return std::nullopt;
  return static_cast<std::uint16_t>(value);
}

std::optional<HostPort> split_host_port(std::string_view text) {
  HostPort out;
  std::string_view rest;
  if (!text.empty() && text.front() == '[') {
    const std::size_t close = text.find(']');
    if (close == std::string_view::npos) return std::nullopt;
    out.name = lower(text.substr(0, close + 1));
    rest = text.substr(close + 1);
  } else {
    const std::size_t colon = text.find(':');
    out.name = lower(text.substr(0, colon));
    rest = colon == std::string_view::npos ? std::string_view() : text.substr(colon);
  }
  if (out.name.empty()) return std::nullopt;
  // A name of letters, digits, '-', '.' (and an IP literal's ':' within brackets).
  const bool bracketed = out.name.front() == '[';
  for (const char c : out.name) {
    const bool ok = std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '.' ||
                    (bracketed && (c == ':' || c == '[' || c == ']'));
    if (!ok) return std::nullopt;
  }
  if (!rest.empty()) {
    if (rest.front() != ':') return std::nullopt;
    out.port = parse_port(rest.substr(1));
    if (!out.port) return std::nullopt;
  }
  return out;
}

bool is_ip_literal(const std::string& name) {
  boost::system::error_code ec;
  if (name.size() > 2 && name.front() == '[' && name.back() == ']') {
    const auto a = boost::asio::ip::make_address(name.substr(1, name.size() - 2), ec);
    return !ec && a.is_v6();
  }
  const auto a = boost::asio::ip::make_address(name, ec);
  return !ec && a.is_v4();
}

bool is_loopback_name(const std::string& name) {
  if (name == "localhost") return true;
  boost::system::error_code ec;
  const std::string bare =
      name.size() > 2 && name.front() == '[' ? name.substr(1, name.size() - 2) : name;
  const auto a = boost::asio::ip::make_address(bare, ec);
  return !ec && a.is_loopback() && (a.is_v4() == (name.front() != '['));
}

// The web address as a Host or Origin spells it ("[::1]" for ::1).
std::string spelled(const std::string& address) {
  boost::system::error_code ec;
  const auto a = boost::asio::ip::make_address(address, ec);
  if (ec) return lower(address);
  return a.is_v6() ? "[" + a.to_string() + "]" : a.to_string();
}

std::uint16_t default_port(bool tls) { return tls ? 443 : 80; }

// "scheme://host[:port]" in lower case without the scheme's default port, as a browser sends
// it; nullopt for anything else (a path, "null", another scheme).
std::optional<std::string> canonical_origin(std::string_view origin) {
  const std::string o = lower(origin);
  for (const bool tls : {false, true}) {
    const std::string scheme = tls ? "https://" : "http://";
    if (o.rfind(scheme, 0) != 0) continue;
    const std::optional<HostPort> hp = split_host_port(std::string_view(o).substr(scheme.size()));
    if (!hp) return std::nullopt;
    return hp->port && *hp->port != default_port(tls)
               ? scheme + hp->name + ":" + std::to_string(*hp->port)
               : scheme + hp->name;
  }
  return std::nullopt;
}

std::string own_origin(const WebAccess& access) {
  return std::string(access.tls ? "https" : "http") + "://127.0.0.1:" + std::to_string(access.port);
}

}  // namespace

std::optional<std::string> refuse_host(const WebAccess& access, std::string_view host, bool present,
                                       unsigned http_version) {
  if (!present) {
    if (http_version < 11) return std::nullopt;  // HTTP/1.0 had no Host: not a browser
    return std::string("an HTTP/1.1 request needs a Host header");
  }
  const std::string allowed_by =
      "; this gateway answers to localhost, to an IP address (127.0.0.1, [::1], one of the "
      "machine's) and to the names in web.allowed_hosts";
  const std::optional<HostPort> hp = split_host_port(host);
  if (!hp) return "Host '" + std::string(host) + "' is not a host name" + allowed_by;
  // Neither an IP literal nor localhost can be rebound, whatever the port (a proxy may map it).
  if (hp->name == "localhost" || is_ip_literal(hp->name)) return std::nullopt;
  for (const std::string& entry : access.allowed_hosts) {
    if (entry == hp->name) return std::nullopt;  // a name alone: any port
    if (hp->port && entry == hp->name + ":" + std::to_string(*hp->port)) return std::nullopt;
  }
  return "Host '" + std::string(host) + "' is not this gateway's" + allowed_by +
         " (a name reached through DNS is refused unless listed there: DNS rebinding)";
}

std::optional<std::string> refuse_origin(const WebAccess& access, std::string_view origin,
                                         bool present, std::string_view host) {
  if (!present) return std::nullopt;  // not a browser: the tokens decide
  const std::optional<std::string> canonical = canonical_origin(origin);
  for (const std::string& entry : access.allowed_origins) {
    if (canonical && entry == *canonical) return std::nullopt;
  }
  const std::string why =
      "a page from Origin '" + std::string(origin) +
      "' may not open the WebSocket API: only the gateway's own page (" + own_origin(access) +
      " or another loopback spelling of it) and the origins in web.allowed_origins may";
  const std::string scheme = access.tls ? "https://" : "http://";
  if (!canonical || canonical->rfind(scheme, 0) != 0) return why;
  const std::optional<HostPort> hp =
      split_host_port(std::string_view(*canonical).substr(scheme.size()));
  if (!hp || hp->port.value_or(default_port(access.tls)) != access.port) return why;
  const std::optional<HostPort> request_host = split_host_port(host);
  const bool own = is_loopback_name(hp->name) || hp->name == spelled(access.address) ||
                   (request_host && request_host->name == hp->name);
  return own ? std::nullopt : std::optional<std::string>(why);
}

std::string normalized_allowed_host(std::string_view entry, std::string& error) {
  const std::optional<HostPort> hp = split_host_port(entry);
  if (!hp) {
    error = "'" + std::string(entry) +
            "' is not a host: give a name or an IP address, with ':port' to allow that port "
            "alone ([v6] in brackets), no scheme and no path";
    return {};
  }
  return hp->port ? hp->name + ":" + std::to_string(*hp->port) : hp->name;
}

std::string normalized_allowed_origin(std::string_view entry, std::string& error) {
  if (std::optional<std::string> canonical = canonical_origin(entry)) return *canonical;
  error = "'" + std::string(entry) +
          "' is not an origin: give a scheme, a host and a port as the browser sends them "
          "(http://name:port or https://name), no path and no trailing '/'";
  return {};
}

}  // namespace braccio::gateway
