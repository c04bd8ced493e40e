#include <utility>

#include "braccio/server/server.hpp"

#include <gtest/gtest.h>

#include <boost/asio.hpp>
#include <string>

#include "fake_backend.hpp"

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

}  // namespace
}  // namespace braccio::gateway
