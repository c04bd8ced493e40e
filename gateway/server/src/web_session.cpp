// The web port's static files; its sessions are web_socket_peer.cpp and http_session.cpp.
#include "braccio/server/web_session.hpp"

#include <algorithm>
#include <array>

namespace braccio::gateway {

namespace beast = boost::beast;
namespace http = beast::http;

namespace {

// Whether `inner` is `outer` or below it, both canonical.
bool is_under(const std::filesystem::path& outer, const std::filesystem::path& inner) {
  auto o = outer.begin();
  auto i = inner.begin();
  for (; o != outer.end(); ++o, ++i) {
    if (i == inner.end() || *o != *i) return false;
  }
  return true;
}

StaticLookup refused(http::status status, std::string why) {
  StaticLookup r;
  r.status = status;
  r.error = std::move(why);
  return r;
}

}  // namespace

std::string_view web_content_type(const std::filesystem::path& file) {
  static constexpr std::array<std::pair<std::string_view, std::string_view>, 7> kTypes{{
      {".html", "text/html; charset=utf-8"},
      {".js", "text/javascript; charset=utf-8"},
      {".css", "text/css; charset=utf-8"},
      {".json", "application/json"},
      {".png", "image/png"},
      {".svg", "image/svg+xml"},
      {".urdf", "application/xml"},
  }};
  const std::string ext = file.extension().string();
  for (const auto& [e, type] : kTypes) {
    if (ext == e) return type;
  }
  return {};
}

StaticLookup lookup_static_file(const std::filesystem::path& root, std::string_view target) {
  target = target.substr(0, target.find_first_of("?#"));
  if (target.empty() || target.front() != '/')
    return refused(http::status::bad_request,
                   "the request target must be an absolute path such as /index.html");
  std::string relative(target.substr(1));
  if (relative.empty() || relative.back() == '/') relative += "index.html";
  // Refused by its segments, before the file system is asked anything about them.
  std::size_t begin = 0;
  while (begin <= relative.size()) {
    const std::size_t end = std::min(relative.find('/', begin), relative.size());
    const std::string_view segment = std::string_view(relative).substr(begin, end - begin);
    if (segment == "..")
      return refused(http::status::forbidden,
                     "'..' is not served: every file is under the web root");
    if (segment.find_first_of(std::string_view("\\\0", 2)) != std::string_view::npos)
      return refused(http::status::bad_request, "a path segment holds a backslash or a NUL");
    begin = end + 1;
  }
  const std::filesystem::path file = root / relative;
  const std::string_view type = web_content_type(file);
  if (type.empty())
    return refused(
        http::status::not_found,
        std::string(target) + ": not served (only .html .js .css .json .png .svg .urdf files are)");
  std::error_code ec;
  const std::filesystem::path real_root = std::filesystem::canonical(root, ec);
  if (ec)
    return refused(http::status::not_found,
                   "no web root: web.root (" + root.string() + ") is not a directory");
  const std::filesystem::path real_file = std::filesystem::canonical(file, ec);
  if (ec || !std::filesystem::is_regular_file(real_file, ec) || !is_under(real_root, real_file))
    return refused(http::status::not_found, std::string(target) + ": no such file here");
  StaticLookup found;
  found.file = real_file;
  found.content_type = type;
  return found;
}

// --- WebSocketPeer

}  // namespace braccio::gateway
