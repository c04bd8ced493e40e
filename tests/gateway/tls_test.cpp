// TLS on the gateway's TCP port (listen.tls), with certificates the test makes with the openssl
// command line: a verified connection is served, a client trusting another CA refuses the
// server, and a plain client is told what the port speaks without disturbing the server.
#include <utility>

#include <gtest/gtest.h>
#include <sys/socket.h>
#include <sys/time.h>

#include <array>
#include <boost/asio.hpp>
#include <boost/asio/ssl.hpp>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <thread>

#include "braccio/api/wire_frame.hpp"
#include "braccio/server/config.hpp"
#include "braccio/server/server.hpp"
#include "default_arm.hpp"
#include "fake_backend.hpp"
#include "read_until_closed.hpp"
#include "test_certificates.hpp"

namespace braccio::gateway {
namespace {

namespace asio = boost::asio;
namespace ssl = asio::ssl;
using asio::ip::tcp;

using test_support::arm;

using test_support::Certificates;

class TlsGateway {
 public:
  explicit TlsGateway(const Config& config) : server_(io_, config, arm(), backend_) {
    server_.start();
    runner_ = std::thread([this] { io_.run(); });
  }
  ~TlsGateway() {
    asio::post(io_, [this] { server_.shutdown("test over"); });
    runner_.join();
  }
  std::uint16_t port() const { return server_.port(); }
  std::size_t sessions() const { return server_.session_count(); }

 private:
  asio::io_context io_;
  test_support::FakeBackend backend_;
  Server server_;
  std::thread runner_;
};

Config tls_config(const Certificates& c) {
  Config config;
  config.port = 0;
  config.tls.cert = c.file("server.pem");
  config.tls.key = c.file("server.key");
  return config;
}

v1::ClientMessage hello() {
  v1::ClientMessage m;
  m.set_request_id(1);
  m.mutable_hello()->set_protocol_version(1);
  m.mutable_hello()->set_client_name("tls test");
  return m;
}

// The next message read over `stream`, or nothing once it ends.
template <typename Stream>
std::optional<v1::ServerMessage> read_message(Stream& stream) {
  WireFrameDecoder decoder(64 << 20);
  std::array<char, 8192> buffer{};
  for (;;) {
    boost::system::error_code ec;
    const std::size_t n = stream.read_some(asio::buffer(buffer), ec);
    if (ec) return std::nullopt;
    std::string_view data(buffer.data(), n);
    if (decoder.next(data) == WireFrameDecoder::Status::kFrame) {
      v1::ServerMessage m;
      m.ParseFromString(decoder.body());
      return m;
    }
  }
}

struct TlsClient {
  TlsClient(std::uint16_t port, const std::filesystem::path& ca, const std::string& host_name)
      : context(ssl::context::tls_client), stream(io, context) {
    context.load_verify_file(ca.string());
    stream.set_verify_mode(ssl::verify_peer);
    stream.set_verify_callback(ssl::host_name_verification(host_name));
    stream.next_layer().connect(tcp::endpoint(asio::ip::address_v4::loopback(), port));
    timeval tv{5, 0};
    setsockopt(stream.next_layer().native_handle(), SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  }
  asio::io_context io;
  ssl::context context;
  ssl::stream<tcp::socket> stream;
};

TEST(Tls, AClientThatVerifiesTheServersCertificateIsServed) {
  Certificates certs;
  ASSERT_TRUE(certs.ok()) << "openssl could not make the test's certificates";
  TlsGateway g(tls_config(certs));
  TlsClient c(g.port(), certs.file("ca.pem"), "localhost");
  boost::system::error_code ec;
  c.stream.handshake(ssl::stream_base::client, ec);
  ASSERT_FALSE(ec) << ec.message();
  asio::write(c.stream, asio::buffer(encode_wire_frame(hello())));
  const std::optional<v1::ServerMessage> welcome = read_message(c.stream);
  ASSERT_TRUE(welcome && welcome->has_welcome()) << (welcome ? welcome->DebugString() : "none");
}

TEST(Tls, AClientTrustingAnotherCaOrNameRefusesTheServer) {
  Certificates certs;
  ASSERT_TRUE(certs.ok());
  TlsGateway g(tls_config(certs));
  {
    TlsClient c(g.port(), certs.file("other.pem"), "localhost");
    boost::system::error_code ec;
    c.stream.handshake(ssl::stream_base::client, ec);
    ASSERT_TRUE(ec) << "a certificate from an untrusted CA was accepted";
    const long verify = SSL_get_verify_result(c.stream.native_handle());
    EXPECT_NE(verify, X509_V_OK);
    EXPECT_NE(std::string(X509_verify_cert_error_string(verify)).find("issuer"), std::string::npos)
        << X509_verify_cert_error_string(verify);
  }
  {
    TlsClient c(g.port(), certs.file("ca.pem"), "arm.example.org");
    boost::system::error_code ec;
    c.stream.handshake(ssl::stream_base::client, ec);
    EXPECT_TRUE(ec) << "a certificate for another host name was accepted";
  }
  // The server goes on serving a good client.
  TlsClient good(g.port(), certs.file("ca.pem"), "127.0.0.1");
  boost::system::error_code ec;
  good.stream.handshake(ssl::stream_base::client, ec);
  ASSERT_FALSE(ec) << ec.message();
}

TEST(Tls, APlainClientIsToldThePortSpeaksTlsAndTheServerGoesOn) {
  Certificates certs;
  ASSERT_TRUE(certs.ok());
  TlsGateway g(tls_config(certs));
  asio::io_context io;
  tcp::socket plain(io);
  plain.connect(tcp::endpoint(asio::ip::address_v4::loopback(), g.port()));
  asio::write(plain, asio::buffer(encode_wire_frame(hello())));
  const std::vector<v1::ServerMessage> got = test_support::read_until_closed(plain);
  ASSERT_EQ(got.size(), 1u);
  ASSERT_TRUE(got[0].has_goodbye());
  EXPECT_NE(got[0].goodbye().reason().message().find("speaks TLS"), std::string::npos)
      << got[0].DebugString();
  TlsClient good(g.port(), certs.file("ca.pem"), "localhost");
  boost::system::error_code ec;
  good.stream.handshake(ssl::stream_base::client, ec);
  ASSERT_FALSE(ec) << ec.message();
  asio::write(good.stream, asio::buffer(encode_wire_frame(hello())));
  const std::optional<v1::ServerMessage> welcome = read_message(good.stream);
  EXPECT_TRUE(welcome && welcome->has_welcome());
}

// The TLS handshake, then Hello and its Welcome.
void handshake_and_hello(TlsClient& c) {
  boost::system::error_code ec;
  c.stream.handshake(ssl::stream_base::client, ec);
  ASSERT_FALSE(ec) << ec.message();
  asio::write(c.stream, asio::buffer(encode_wire_frame(hello())));
  const std::optional<v1::ServerMessage> welcome = read_message(c.stream);
  ASSERT_TRUE(welcome && welcome->has_welcome());
}

// A welcomed client that sends the first bytes of a TLS record and no more holds no slot for
// ever: the record is bounded by frame_timeout_s as a half-sent frame is.
TEST(Tls, ATlsRecordLeftHalfSentIsClosedWithinTheFrameTimeout) {
  Certificates certs;
  ASSERT_TRUE(certs.ok());
  Config config = tls_config(certs);
  config.limits.frame_timeout_s = 0.4;
  TlsGateway g(config);
  TlsClient c(g.port(), certs.file("ca.pem"), "localhost");
  ASSERT_NO_FATAL_FAILURE(handshake_and_hello(c));
  // An application-data record's header announcing 256 bytes, then 10 of them, past TLS.
  const std::string half(
      "\x17\x03\x03\x01\x00"
      "0123456789",
      15);
  const auto sent = std::chrono::steady_clock::now();
  asio::write(c.stream.next_layer(), asio::buffer(half));
  std::optional<v1::ServerMessage> m;
  while ((m = read_message(c.stream)) && !m->has_goodbye()) {
  }
  const auto took = std::chrono::steady_clock::now() - sent;
  ASSERT_TRUE(m) << "closed without a Goodbye";
  EXPECT_EQ(m->goodbye().reason().code(), v1::MALFORMED_FRAME) << m->DebugString();
  EXPECT_NE(m->goodbye().reason().message().find("limits.frame_timeout_s"), std::string::npos);
  EXPECT_GE(took, std::chrono::milliseconds(350));
  EXPECT_LT(took, std::chrono::seconds(3)) << "the bound is frame_timeout_s and a watch period";
  for (int i = 0; i < 100 && g.sessions() > 0; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  EXPECT_EQ(g.sessions(), 0u) << "the connection's slot came back";
}

// A welcomed client that stays silent between records is no half-sent record: kept.
TEST(Tls, AnIdleTlsClientOutlivesTheFrameTimeout) {
  Certificates certs;
  ASSERT_TRUE(certs.ok());
  Config config = tls_config(certs);
  config.limits.frame_timeout_s = 0.2;
  TlsGateway g(config);
  TlsClient c(g.port(), certs.file("ca.pem"), "localhost");
  ASSERT_NO_FATAL_FAILURE(handshake_and_hello(c));
  std::this_thread::sleep_for(std::chrono::milliseconds(1000));
  v1::ClientMessage ping;
  ping.set_request_id(2);
  ping.mutable_ping()->set_payload("still here");
  asio::write(c.stream, asio::buffer(encode_wire_frame(ping)));
  const std::optional<v1::ServerMessage> pong = read_message(c.stream);
  ASSERT_TRUE(pong) << "closed while idle";
  EXPECT_TRUE(pong->has_pong()) << pong->DebugString();
}

TEST(Tls, ACertificateOrKeyThatCannotBeLoadedIsRefusedNamingTheKey) {
  Certificates certs;
  ASSERT_TRUE(certs.ok());
  asio::io_context io;
  test_support::FakeBackend backend;
  Config missing = tls_config(certs);
  missing.tls.cert = certs.file("nowhere.pem");
  try {
    Server s(io, missing, arm(), backend);
    ADD_FAILURE() << "a missing certificate was accepted";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("listen.tls.cert"), std::string::npos) << e.what();
  }
  Config mismatched = tls_config(certs);
  mismatched.tls.key = certs.file("other.key");
  try {
    Server s(io, mismatched, arm(), backend);
    ADD_FAILURE() << "a key of another certificate was accepted";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("listen.tls.key"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace braccio::gateway
