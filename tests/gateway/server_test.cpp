#include <utility>

#include "braccio/server/server.hpp"

#include <gtest/gtest.h>

#include <array>
#include <boost/asio.hpp>
#include <chrono>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

#include <sys/socket.h>
#include <sys/time.h>

#include "braccio/api/wire_frame.hpp"
#include "fake_backend.hpp"
#include "read_until_closed.hpp"

namespace braccio::gateway {
namespace {

const model::ArmModel& arm() {
  static const model::ArmModel m = model::ArmModel::load(BRACCIO_DEFAULT_URDF);
  return m;
}

// A bind failure once said only "Address already in use": it names the address and the port.
TEST(Server, ABindFailureNamesTheAddressAndThePort) {
  boost::asio::io_context io;
  boost::asio::ip::tcp::acceptor taken(
      io, boost::asio::ip::tcp::endpoint(boost::asio::ip::address_v4::loopback(), 0));
  Config config;
  config.listen_address = "127.0.0.1";
  config.port = taken.local_endpoint().port();
  test_support::FakeBackend backend;
  try {
    // reuse_address lets a second listener share a port on some systems only after the first
    // is gone; a port with a live listener is refused on Linux.
    Server server(io, config, arm(), backend);
    ADD_FAILURE() << "a second server bound port " << config.port;
  } catch (const std::runtime_error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("127.0.0.1"), std::string::npos) << m;
    EXPECT_NE(m.find("port " + std::to_string(config.port)), std::string::npos) << m;
  }
}

// Connections once had no cap: past limits.max_connections a client is told OVERLOADED and
// closed, and those already connected are not disturbed.
TEST(Server, PastTheConnectionLimitANewClientIsToldOverloaded) {
  namespace asio = boost::asio;
  asio::io_context io;
  Config config;
  config.port = 0;
  config.limits.max_connections = 2;
  config.limits.slow_client_grace_s = 0.2;
  test_support::FakeBackend backend;
  Server server(io, config, arm(), backend);
  server.start();
  std::thread runner([&] { io.run(); });
  const asio::ip::tcp::endpoint at(asio::ip::address_v4::loopback(), server.port());
  asio::io_context client_io;
  std::vector<asio::ip::tcp::socket> kept;
  for (int i = 0; i < 2; ++i) {
    kept.emplace_back(client_io);
    kept.back().connect(at);
  }
  // The two are served: wait until the server has them.
  for (int i = 0; i < 300 && server.session_count() < 2; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  EXPECT_EQ(server.session_count(), 2u);
  asio::ip::tcp::socket third(client_io);
  third.connect(at);
  const std::vector<v1::ServerMessage> got = test_support::read_until_closed(third);
  ASSERT_EQ(got.size(), 1u);
  ASSERT_TRUE(got[0].has_goodbye());
  EXPECT_EQ(got[0].goodbye().reason().code(), v1::OVERLOADED);
  EXPECT_NE(got[0].goodbye().reason().message().find("limits.max_connections"), std::string::npos);
  // The first two still answer.
  v1::ClientMessage hello;
  hello.set_request_id(1);
  hello.mutable_hello()->set_protocol_version(1);
  asio::write(kept[0], asio::buffer(encode_wire_frame(hello)));
  std::array<char, 8192> buffer{};
  timeval tv{3, 0};
  setsockopt(kept[0].native_handle(), SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  boost::system::error_code ec;
  const std::size_t n = kept[0].read_some(asio::buffer(buffer), ec);
  ASSERT_FALSE(ec) << ec.message();
  WireFrameDecoder decoder(1 << 20);
  std::string_view data(buffer.data(), n);
  ASSERT_EQ(decoder.next(data), WireFrameDecoder::Status::kFrame);
  v1::ServerMessage welcome;
  ASSERT_TRUE(welcome.ParseFromString(decoder.body()));
  EXPECT_TRUE(welcome.has_welcome());
  asio::post(io, [&] { server.shutdown("test over"); });
  runner.join();
}

}  // namespace
}  // namespace braccio::gateway
