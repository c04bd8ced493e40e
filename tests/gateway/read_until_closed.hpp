#pragma once
// What a raw test client reads until the server closes the connection, as messages: the
// tests' view of a goodbye. Reads give up after 3 s (SO_RCVTIMEO), so a missing close fails
// the test's assertions instead of hanging it.

#include <sys/socket.h>
#include <sys/time.h>

#include <array>
#include <boost/asio.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "braccio/api.hpp"
#include "braccio/api/wire_frame.hpp"

namespace braccio::gateway::test_support {

inline std::vector<v1::ServerMessage> read_until_closed(boost::asio::ip::tcp::socket& client) {
  timeval tv{3, 0};
  setsockopt(client.native_handle(), SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  std::string bytes;
  std::array<char, 4096> buffer{};
  boost::system::error_code ec;
  while (!ec) {
    const std::size_t n = client.read_some(boost::asio::buffer(buffer), ec);
    bytes.append(buffer.data(), n);
  }
  std::vector<v1::ServerMessage> got;
  WireFrameDecoder decoder(1 << 20);
  std::string_view data(bytes);
  while (!data.empty() && decoder.next(data) == WireFrameDecoder::Status::kFrame) {
    got.emplace_back();
    if (!got.back().ParseFromString(decoder.body())) got.pop_back();
  }
  return got;
}

}  // namespace braccio::gateway::test_support
