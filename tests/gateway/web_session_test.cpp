// The web port against a real Server on a real twin backend: a Beast WebSocket client and an
// HTTP client over real sockets, and the config's web section.
#include <utility>

#include "braccio/server/web_session.hpp"

#include <gtest/gtest.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <unistd.h>

#include <array>
#include <boost/asio.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/ssl.hpp>
#include <boost/beast/websocket.hpp>
#include <boost/beast/websocket/ssl.hpp>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <thread>

#include "braccio/api/wire_frame.hpp"
#include "braccio/backends/backend_factory.hpp"
#include "braccio/common/build_paths.hpp"
#include "braccio/server/config.hpp"
#include "braccio/server/server.hpp"
#include "default_arm.hpp"
#include "test_certificates.hpp"
#include "time_scale.hpp"

namespace braccio::gateway {
namespace {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using asio::ip::tcp;

using test_support::arm;

const std::filesystem::path kConfigDir = braccio::build_paths::urdf().parent_path() / "config";

// A blocked read fails the test instead of hanging it.
void bound_reads(tcp::socket& socket) {
  timeval tv{10, 0};
  ::setsockopt(socket.native_handle(), SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
}

// A gateway on the twin (as fast as the CPU allows) with its web port on an OS-chosen port.
class WebGateway {
 public:
  explicit WebGateway(const std::string& extra_yaml = "", const TlsConfig& tls = {})
      : config_(with_tls(parse_config("backend: {kind: twin, twin: {scene: ../scenes/default.yaml, "
                                      "pacing: max}}\nlisten: {port: 0}\nlog: {level: warn}\n" +
                                          extra_yaml,
                                      kConfigDir),
                         tls)),
        backend_(make_backend(config_.backend, arm())),
        server_(io_, config_, arm(), *backend_) {
    server_.start();
    runner_ = std::thread([this] { io_.run(); });
  }
  ~WebGateway() {
    stop();
    backend_->stop();
  }
  void stop() {
    if (!runner_.joinable()) return;
    asio::post(io_, [this] { server_.shutdown("the test is over"); });
    runner_.join();
  }
  std::uint16_t web_port() const { return server_.web_port(); }
  std::uint16_t tcp_port() const { return server_.port(); }

 private:
  static Config with_tls(Config c, const TlsConfig& tls) {
    c.tls = tls;
    return c;
  }
  asio::io_context io_;
  Config config_;
  std::unique_ptr<Backend> backend_;
  Server server_;
  std::thread runner_;
};

constexpr const char* kWebOn = "web: {enabled: true, port: 0}\n";

class WsClient {
 public:
  explicit WsClient(std::uint16_t port) : ws_(io_) {
    ws_.next_layer().connect(tcp::endpoint(asio::ip::address_v4::loopback(), port));
    bound_reads(ws_.next_layer());
    ws_.handshake("127.0.0.1:" + std::to_string(port), std::string(kWebSocketTarget));
    ws_.binary(true);
  }
  void send(const v1::ClientMessage& m) {
    const std::string bytes = m.SerializeAsString();
    ws_.write(asio::buffer(bytes));
  }
  void send_binary(const std::string& bytes) { ws_.write(asio::buffer(bytes)); }
  void send_text(const std::string& text) {
    ws_.text(true);
    ws_.write(asio::buffer(text));
    ws_.binary(true);
  }
  /// The next message, or nothing once the server has closed (close_reason() says how).
  std::optional<v1::ServerMessage> read() {
    beast::flat_buffer buffer;
    beast::error_code ec;
    ws_.read(buffer, ec);
    if (ec == websocket::error::closed) return std::nullopt;
    if (ec) throw beast::system_error(ec);
    EXPECT_TRUE(ws_.got_binary());
    v1::ServerMessage m;
    const auto data = buffer.cdata();
    EXPECT_TRUE(m.ParseFromArray(data.data(), static_cast<int>(data.size())))
        << "a WebSocket message is one ServerMessage, no length prefix";
    return m;
  }
  /// The next message that `want` accepts (others skipped), or fails the test.
  template <typename Want>
  v1::ServerMessage read_until(Want want) {
    for (int i = 0; i < 100000; ++i) {
      std::optional<v1::ServerMessage> m = read();
      if (!m) {
        ADD_FAILURE() << "closed before the message awaited";
        return {};
      }
      if (want(*m)) return *m;
    }
    ADD_FAILURE() << "the message awaited never came";
    return {};
  }
  websocket::close_reason close_reason() const { return ws_.reason(); }
  /// Bytes straight onto the TCP stream, past the WebSocket framing.
  void send_raw(const std::string& bytes) { asio::write(ws_.next_layer(), asio::buffer(bytes)); }
  /// Bytes straight off the TCP stream until the server ends it (true) or reads time out.
  bool read_raw_until_eof(std::string& bytes) {
    std::array<char, 4096> chunk;
    for (;;) {
      beast::error_code ec;
      const std::size_t n = ws_.next_layer().read_some(asio::buffer(chunk), ec);
      bytes.append(chunk.data(), n);
      if (ec) return ec == asio::error::eof || ec == asio::error::connection_reset;
    }
  }

  v1::ServerMessage hello() {
    v1::ClientMessage m;
    m.set_request_id(1);
    m.mutable_hello()->set_protocol_version(1);
    m.mutable_hello()->set_client_name("web test");
    send(m);
    return read_until([](const v1::ServerMessage& r) { return r.request_id() == 1; });
  }

 private:
  asio::io_context io_;
  websocket::stream<tcp::socket> ws_;
};

TEST(WebSocketPeer, HelloJointMoveToSucceededAndTelemetry) {
  WebGateway gateway(kWebOn);
  ASSERT_NE(gateway.web_port(), 0);
  WsClient client(gateway.web_port());
  const v1::ServerMessage welcome = client.hello();
  ASSERT_TRUE(welcome.has_welcome()) << welcome.DebugString();
  EXPECT_EQ(welcome.welcome().protocol_version(), 1u);
  EXPECT_NE(welcome.welcome().session_id(), 0u);

  v1::ClientMessage submit;
  submit.set_request_id(2);
  v1::JointMove* move = submit.mutable_submit_job()->mutable_spec()->mutable_joint_move();
  for (double deg : {90.0, 120.0, 60.0, 90.0, 90.0, 73.0}) move->add_servo_deg(deg);
  client.send(submit);
  const v1::ServerMessage reply =
      client.read_until([](const v1::ServerMessage& m) { return m.request_id() == 2; });
  ASSERT_TRUE(reply.has_submit_job_reply()) << reply.DebugString();
  ASSERT_EQ(reply.submit_job_reply().state(), v1::JOB_STATE_QUEUED) << reply.DebugString();
  const std::uint64_t job_id = reply.submit_job_reply().job_id();
  const v1::ServerMessage done = client.read_until([&](const v1::ServerMessage& m) {
    return m.has_job_event() && m.job_event().job().job_id() == job_id &&
           m.job_event().job().state() != v1::JOB_STATE_QUEUED &&
           m.job_event().job().state() != v1::JOB_STATE_RUNNING;
  });
  EXPECT_EQ(done.job_event().job().state(), v1::JOB_STATE_SUCCEEDED) << done.DebugString();

  v1::ClientMessage subscribe;
  subscribe.set_request_id(3);
  subscribe.mutable_subscribe()->set_rate_hz(50);
  client.send(subscribe);
  const v1::ServerMessage ack =
      client.read_until([](const v1::ServerMessage& m) { return m.request_id() == 3; });
  EXPECT_TRUE(ack.has_ack()) << ack.DebugString();
  const v1::ServerMessage first =
      client.read_until([](const v1::ServerMessage& m) { return m.has_telemetry(); });
  const v1::ServerMessage second =
      client.read_until([](const v1::ServerMessage& m) { return m.has_telemetry(); });
  EXPECT_GT(second.telemetry().seq(), first.telemetry().seq());
  ASSERT_EQ(second.telemetry().commanded_servo_deg_size(), 6);
  EXPECT_NEAR(second.telemetry().commanded_servo_deg(1), 120.0, 0.5);
}

// One hub for both transports: a job a TCP client submits is pushed to a subscribed web page.
TEST(WebSocketPeer, AWebSubscriberSeesATcpClientsJob) {
  WebGateway gateway(kWebOn);
  WsClient page(gateway.web_port());
  ASSERT_TRUE(page.hello().has_welcome());
  v1::ClientMessage subscribe;
  subscribe.set_request_id(2);
  subscribe.mutable_subscribe()->set_rate_hz(1);
  page.send(subscribe);
  ASSERT_TRUE(
      page.read_until([](const v1::ServerMessage& m) { return m.request_id() == 2; }).has_ack());

  asio::io_context io;
  tcp::socket tcp_client(io);
  tcp_client.connect(tcp::endpoint(asio::ip::address_v4::loopback(), gateway.tcp_port()));
  v1::ClientMessage hello;
  hello.set_request_id(1);
  hello.mutable_hello()->set_protocol_version(1);
  hello.mutable_hello()->set_client_name("tcp client");
  v1::ClientMessage submit;
  submit.set_request_id(2);
  v1::JointMove* move = submit.mutable_submit_job()->mutable_spec()->mutable_joint_move();
  for (double deg : {90.0, 100.0, 80.0, 90.0, 90.0, 73.0}) move->add_servo_deg(deg);
  asio::write(tcp_client, asio::buffer(encode_wire_frame(hello) + encode_wire_frame(submit)));

  const v1::ServerMessage event =
      page.read_until([](const v1::ServerMessage& m) { return m.has_job_event(); });
  EXPECT_EQ(event.job_event().job().submitted_by(), "tcp client") << event.DebugString();
}

TEST(WebSocketPeer, TheConfigsTokenIsRequiredOfWebClientsToo) {
  WebGateway gateway(std::string(kWebOn) + "auth: {token: sesame}\n");
  WsClient client(gateway.web_port());
  const v1::ServerMessage refused = client.hello();
  ASSERT_TRUE(refused.has_error()) << refused.DebugString();
  EXPECT_EQ(refused.error().code(), v1::UNAUTHENTICATED);
}

TEST(WebSocketPeer, AMalformedMessageIsAnErrorAndTheSessionGoesOn) {
  WebGateway gateway(kWebOn);
  WsClient client(gateway.web_port());
  ASSERT_TRUE(client.hello().has_welcome());
  client.send_binary(std::string("\xff\xff\xff", 3));  // field 0 with a truncated varint
  const std::optional<v1::ServerMessage> error = client.read();
  ASSERT_TRUE(error && error->has_error());
  EXPECT_EQ(error->request_id(), 0u);
  EXPECT_EQ(error->error().code(), v1::MALFORMED_FRAME) << error->DebugString();
  v1::ClientMessage ping;
  ping.set_request_id(7);
  ping.mutable_ping()->set_payload("still here");
  client.send(ping);
  const v1::ServerMessage pong =
      client.read_until([](const v1::ServerMessage& m) { return m.request_id() == 7; });
  EXPECT_EQ(pong.pong().payload(), "still here");
}

TEST(WebSocketPeer, ATextMessageIsRefusedWithAGoodbyeThenACloseFrame) {
  WebGateway gateway(kWebOn);
  WsClient client(gateway.web_port());
  ASSERT_TRUE(client.hello().has_welcome());
  client.send_text("{\"hello\": {}}");
  const std::optional<v1::ServerMessage> goodbye = client.read();
  ASSERT_TRUE(goodbye && goodbye->has_goodbye());
  EXPECT_EQ(goodbye->goodbye().reason().code(), v1::MALFORMED_FRAME);
  EXPECT_NE(goodbye->goodbye().reason().message().find("binary"), std::string::npos);
  EXPECT_FALSE(client.read()) << "the Goodbye is the last message";
  EXPECT_EQ(client.close_reason().code, websocket::close_code::unknown_data);
}

TEST(WebSocketPeer, NoHelloInTimeIsAGoodbye) {
  WebGateway gateway(std::string(kWebOn) + "limits: {hello_timeout_s: 0.2}\n");
  WsClient client(gateway.web_port());
  const std::optional<v1::ServerMessage> goodbye = client.read();
  ASSERT_TRUE(goodbye && goodbye->has_goodbye());
  EXPECT_EQ(goodbye->goodbye().reason().code(), v1::HELLO_REQUIRED);
  EXPECT_FALSE(client.read());
  EXPECT_EQ(client.close_reason().code, websocket::close_code::normal);
}

TEST(WebSocketPeer, AMessageOverTheFrameLimitIsClosedTooBig) {
  WebGateway gateway(std::string(kWebOn) + "limits: {max_frame_bytes: 64}\n");
  WsClient client(gateway.web_port());
  v1::ClientMessage ping;
  ping.set_request_id(1);
  ping.mutable_ping()->set_payload(std::string(100, 'x'));
  client.send(ping);
  EXPECT_FALSE(client.read());
  EXPECT_EQ(client.close_reason().code, websocket::close_code::too_big);
}

TEST(WebSocketPeer, PastTheConnectionLimitAWebClientIsToldOverloaded) {
  WebGateway gateway(std::string(kWebOn) + "limits: {max_connections: 1}\n");
  WsClient first(gateway.web_port());
  ASSERT_TRUE(first.hello().has_welcome());
  WsClient second(gateway.web_port());
  const std::optional<v1::ServerMessage> goodbye = second.read();
  ASSERT_TRUE(goodbye && goodbye->has_goodbye());
  EXPECT_EQ(goodbye->goodbye().reason().code(), v1::OVERLOADED);
}

// A client that sends and never reads: its unread answers are bounded as a TCP client's are.
TEST(WebSocketPeer, AClientThatDoesNotReadIsToldSlowConsumer) {
  // The grace outlasts the client's own sending (slower in a sanitizer build), after which a
  // close would meet its next write as a reset.
  WebGateway gateway(std::string(kWebOn) +
                     "limits: {max_frame_bytes: 65536, max_pending_bytes: 131072, "
                     "max_pending_events: 8, slow_client_grace_s: " +
                     std::to_string(braccio::testing::scaled_seconds(1.0)) + "}\n");
  WsClient client(gateway.web_port());
  ASSERT_TRUE(client.hello().has_welcome());
  v1::ClientMessage ping;
  ping.mutable_ping()->set_payload(std::string(60000, 'x'));
  // Far more than the socket buffers hold: the rest waits in the peer's queue.
  for (std::uint64_t i = 0; i < 400; ++i) {
    ping.set_request_id(10 + i);
    client.send(ping);
  }
  const v1::ServerMessage goodbye =
      client.read_until([](const v1::ServerMessage& m) { return m.has_goodbye(); });
  EXPECT_EQ(goodbye.goodbye().reason().code(), v1::SLOW_CONSUMER) << goodbye.DebugString();
  EXPECT_FALSE(client.read()) << "the Goodbye is the last message";
}

TEST(WebSocketPeer, ShutdownSaysGoodbyeToWebClients) {
  WebGateway gateway(kWebOn);
  WsClient client(gateway.web_port());
  ASSERT_TRUE(client.hello().has_welcome());
  std::thread stopper([&] { gateway.stop(); });
  const v1::ServerMessage goodbye =
      client.read_until([](const v1::ServerMessage& m) { return m.has_goodbye(); });
  EXPECT_EQ(goodbye.goodbye().reason().code(), v1::SHUTTING_DOWN);
  EXPECT_FALSE(client.read());
  stopper.join();
}

// A client frame's header as the wire has it: FIN and opcode, then the payload length (< 126)
// with the mask bit, then a mask key.
std::string masked_header(unsigned char fin_and_opcode, unsigned char payload_bytes) {
  return {static_cast<char>(fin_and_opcode), static_cast<char>(0x80 | payload_bytes), 1, 2, 3, 4};
}
constexpr unsigned char kFinalBinary = 0x82;
constexpr unsigned char kFirstBinary = 0x02;  // FIN = 0: continuation frames follow
constexpr unsigned char kFinalContinuation = 0x80;

// The grace well past the clients' sleeps below: the Goodbye, then the close frame, are read
// before the server ends the connection (a close reply after that would meet a reset).
constexpr const char* kHalfSecondFrames =
    "limits: {frame_timeout_s: 0.5, slow_client_grace_s: 4}\n";

// After the Goodbye, the close frame (policy error, 1008) and nothing else.
template <typename Client>
void expect_half_sent_goodbye(Client& client, const std::optional<v1::ServerMessage>& goodbye) {
  ASSERT_TRUE(goodbye && goodbye->has_goodbye()) << (goodbye ? goodbye->DebugString() : "closed");
  EXPECT_EQ(goodbye->goodbye().reason().code(), v1::MALFORMED_FRAME);
  EXPECT_NE(goodbye->goodbye().reason().message().find("limits.frame_timeout_s"), std::string::npos)
      << goodbye->DebugString();
  EXPECT_FALSE(client.read()) << "the Goodbye is the last message";
  EXPECT_EQ(client.close_reason().code, websocket::close_code::policy_error);
}

// A message begun and not finished is bounded by limits.frame_timeout_s, as on the TCP port.
// The client reads meanwhile (and so would answer pings).
TEST(WebSocketPeer, AMessageLeftHalfSentIsAGoodbyeWithinTheFrameTimeout) {
  WebGateway gateway(std::string(kWebOn) + kHalfSecondFrames);
  WsClient client(gateway.web_port());
  ASSERT_TRUE(client.hello().has_welcome());
  const auto sent = std::chrono::steady_clock::now();
  client.send_raw(masked_header(kFinalBinary, 100) + std::string(10, 'x'));  // 10 of 100 bytes
  const std::optional<v1::ServerMessage> goodbye = client.read();
  const double waited =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - sent).count();
  expect_half_sent_goodbye(client, goodbye);
  EXPECT_GE(waited, 0.4) << "not before the frame timeout";
  EXPECT_LT(waited, 5.0);
}

// A header and then nothing at all, not a payload byte nor an answer to a ping: Beast holds the
// header and reports no read, and the bound holds all the same.
TEST(WebSocketPeer, AFrameHeaderAloneIsAGoodbyeWithinTheFrameTimeout) {
  WebGateway gateway(std::string(kWebOn) + kHalfSecondFrames);
  WsClient client(gateway.web_port());
  ASSERT_TRUE(client.hello().has_welcome());
  client.send_raw(masked_header(kFinalBinary, 100));
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));  // neither sends nor reads
  expect_half_sent_goodbye(client, client.read());
}

// A message in frames (a first frame with FIN = 0, then continuations) whose last frame is
// left half-sent, the client silent after it.
TEST(WebSocketPeer, AMessageSplitAcrossFramesLeftUnfinishedIsAGoodbye) {
  WebGateway gateway(std::string(kWebOn) + kHalfSecondFrames);
  WsClient client(gateway.web_port());
  ASSERT_TRUE(client.hello().has_welcome());
  client.send_raw(masked_header(kFirstBinary, 10) + std::string(10, 'x') +
                  masked_header(kFinalContinuation, 50) + std::string(5, 'y'));
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  expect_half_sent_goodbye(client, client.read());
}

// A message finished within the frame timeout though sent in pieces is served.
TEST(WebSocketPeer, AMessageSentInPiecesWithinTheFrameTimeoutIsServed) {
  WebGateway gateway(std::string(kWebOn) + "limits: {frame_timeout_s: 2}\n");
  WsClient client(gateway.web_port());
  ASSERT_TRUE(client.hello().has_welcome());
  v1::ClientMessage ping;
  ping.set_request_id(5);
  ping.mutable_ping()->set_payload("in pieces");
  const std::string body = ping.SerializeAsString();
  ASSERT_LT(body.size(), 126u);
  std::string frame = masked_header(kFinalBinary, static_cast<unsigned char>(body.size()));
  const char key[4] = {1, 2, 3, 4};
  for (std::size_t i = 0; i < body.size(); ++i) frame += static_cast<char>(body[i] ^ key[i % 4]);
  const std::size_t half = frame.size() / 2;
  client.send_raw(frame.substr(0, 3));  // inside the header
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  client.send_raw(frame.substr(3, half - 3));
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  client.send_raw(frame.substr(half));
  const v1::ServerMessage pong =
      client.read_until([](const v1::ServerMessage& m) { return m.request_id() == 5; });
  EXPECT_EQ(pong.pong().payload(), "in pieces") << pong.DebugString();
}

// The bound is on a message in progress: an idle page that reads (and so answers the server's
// pings) stays connected for many frame timeouts.
TEST(WebSocketPeer, AnIdleClientThatReadsOutlivesTheFrameTimeout) {
  WebGateway gateway(std::string(kWebOn) + "limits: {frame_timeout_s: 0.3}\n");
  WsClient client(gateway.web_port());
  ASSERT_TRUE(client.hello().has_welcome());
  v1::ClientMessage subscribe;
  subscribe.set_request_id(2);
  subscribe.mutable_subscribe()->set_rate_hz(1);
  client.send(subscribe);
  for (int i = 0; i < 3; ++i)
    client.read_until([](const v1::ServerMessage& m) { return m.has_telemetry(); });
  v1::ClientMessage ping;
  ping.set_request_id(9);
  ping.mutable_ping()->set_payload("awake");
  client.send(ping);
  EXPECT_EQ(client.read_until([](const v1::ServerMessage& m) { return m.request_id() == 9; })
                .pong()
                .payload(),
            "awake");
}

// A wss client that verifies the test CA's certificate for localhost.
class WssClient {
 public:
  WssClient(std::uint16_t port, const test_support::Certificates& certs)
      : context_(asio::ssl::context::tls_client), ws_(io_, context_) {
    context_.load_verify_file(certs.file("ca.pem").string());
    if (!SSL_set1_host(ws_.next_layer().native_handle(), "localhost"))
      throw std::runtime_error("SSL_set1_host");
    ws_.next_layer().set_verify_mode(asio::ssl::verify_peer);
    beast::get_lowest_layer(ws_).connect(tcp::endpoint(asio::ip::address_v4::loopback(), port));
    bound_reads(beast::get_lowest_layer(ws_));
    ws_.next_layer().handshake(asio::ssl::stream_base::client);
    ws_.handshake("localhost:" + std::to_string(port), std::string(kWebSocketTarget));
    ws_.binary(true);
  }
  v1::ServerMessage hello() {
    v1::ClientMessage m;
    m.set_request_id(1);
    m.mutable_hello()->set_protocol_version(1);
    m.mutable_hello()->set_client_name("wss test");
    ws_.write(asio::buffer(m.SerializeAsString()));
    return read().value_or(v1::ServerMessage{});
  }
  std::optional<v1::ServerMessage> read() {
    beast::flat_buffer buffer;
    beast::error_code ec;
    ws_.read(buffer, ec);
    if (ec == websocket::error::closed) return std::nullopt;
    if (ec) throw beast::system_error(ec);
    v1::ServerMessage m;
    const auto data = buffer.cdata();
    EXPECT_TRUE(m.ParseFromArray(data.data(), static_cast<int>(data.size())));
    return m;
  }
  websocket::close_reason close_reason() const { return ws_.reason(); }
  /// Bytes straight into the TLS stream, past the WebSocket framing.
  void send_raw(const std::string& bytes) { asio::write(ws_.next_layer(), asio::buffer(bytes)); }

 private:
  asio::io_context io_;
  asio::ssl::context context_;
  websocket::stream<beast::ssl_stream<tcp::socket>> ws_;
};

// Between messages a client that sends nothing is pinged, and closed if it answers nothing.
TEST(WebSocketPeer, ASilentClientIsPingedThenClosed) {
  WebGateway gateway(std::string(kWebOn) + "limits: {frame_timeout_s: 0.3}\n");
  WsClient client(gateway.web_port());
  ASSERT_TRUE(client.hello().has_welcome());
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));  // neither sends nor reads
  std::string bytes;
  EXPECT_TRUE(client.read_raw_until_eof(bytes)) << "the server did not end the connection";
  ASSERT_GE(bytes.size(), 2u);
  EXPECT_EQ(static_cast<unsigned char>(bytes[0]), 0x89) << "a ping (FIN, opcode 9) first";
  EXPECT_EQ(bytes.find('\x88'), std::string::npos) << "closed, not a close frame sent";
}

// With listen.tls the web port is https/wss with the same certificate.
TEST(WebSocketPeer, WithListenTlsTheWebPortSpeaksWss) {
  test_support::Certificates certs;
  ASSERT_TRUE(certs.ok()) << "openssl could not make the test's certificates";
  TlsConfig tls;
  tls.cert = certs.file("server.pem");
  tls.key = certs.file("server.key");
  WebGateway gateway(kWebOn, tls);
  asio::io_context io;
  asio::ssl::context context(asio::ssl::context::tls_client);
  context.load_verify_file(certs.file("ca.pem").string());
  websocket::stream<beast::ssl_stream<tcp::socket>> ws(io, context);
  ASSERT_TRUE(SSL_set1_host(ws.next_layer().native_handle(), "localhost"));
  ws.next_layer().set_verify_mode(asio::ssl::verify_peer);
  beast::get_lowest_layer(ws).connect(
      tcp::endpoint(asio::ip::address_v4::loopback(), gateway.web_port()));
  bound_reads(beast::get_lowest_layer(ws));
  ws.next_layer().handshake(asio::ssl::stream_base::client);
  ws.handshake("localhost:" + std::to_string(gateway.web_port()), std::string(kWebSocketTarget));
  ws.binary(true);
  v1::ClientMessage hello;
  hello.set_request_id(1);
  hello.mutable_hello()->set_protocol_version(1);
  hello.mutable_hello()->set_client_name("wss test");
  ws.write(asio::buffer(hello.SerializeAsString()));
  beast::flat_buffer buffer;
  ws.read(buffer);
  v1::ServerMessage welcome;
  const auto data = buffer.cdata();
  ASSERT_TRUE(welcome.ParseFromArray(data.data(), static_cast<int>(data.size())));
  EXPECT_TRUE(welcome.has_welcome()) << welcome.DebugString();
  // A plain ws:// client gets no WebSocket from it.
  EXPECT_THROW(WsClient plain(gateway.web_port()), boost::system::system_error);
}

// The bound on a message begun holds over TLS: a half-sent message, and a header alone.
TEST(WebSocketPeer, OverWssAMessageLeftHalfSentIsAGoodbyeToo) {
  test_support::Certificates certs;
  ASSERT_TRUE(certs.ok()) << "openssl could not make the test's certificates";
  TlsConfig tls;
  tls.cert = certs.file("server.pem");
  tls.key = certs.file("server.key");
  WebGateway gateway(std::string(kWebOn) + kHalfSecondFrames, tls);
  WssClient half_sent(gateway.web_port(), certs);
  ASSERT_TRUE(half_sent.hello().has_welcome());
  half_sent.send_raw(masked_header(kFinalBinary, 100) + std::string(10, 'x'));
  expect_half_sent_goodbye(half_sent, half_sent.read());

  WssClient header_alone(gateway.web_port(), certs);
  ASSERT_TRUE(header_alone.hello().has_welcome());
  header_alone.send_raw(masked_header(kFinalBinary, 100));
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  expect_half_sent_goodbye(header_alone, header_alone.read());
}

TEST(WebSocketPeer, WebOffByDefaultBindsNoWebPort) {
  WebGateway gateway;
  EXPECT_EQ(gateway.web_port(), 0);
}

// --- HTTP

struct WebRoot {
  WebRoot() {
    const std::filesystem::path base =
        std::filesystem::temp_directory_path() / ("braccio-web-test-" + std::to_string(::getpid()));
    std::filesystem::remove_all(base);
    root = base / "root";
    std::filesystem::create_directories(root / "js");
    std::ofstream(root / "index.html") << "<p>index</p>";
    std::ofstream(root / "js" / "app.js") << "export {};";
    std::ofstream(root / "notes.txt") << "not served";
    std::ofstream(base / "secret.html") << "outside";
    std::filesystem::create_symlink(base / "secret.html", root / "link.html");
  }
  ~WebRoot() { std::filesystem::remove_all(root.parent_path()); }
  std::filesystem::path root;
};

http::response<http::string_body> get(std::uint16_t port, const std::string& target) {
  asio::io_context io;
  tcp::socket socket(io);
  socket.connect(tcp::endpoint(asio::ip::address_v4::loopback(), port));
  bound_reads(socket);
  http::request<http::empty_body> request(http::verb::get, target, 11);
  request.set(http::field::host, "127.0.0.1");
  http::write(socket, request);
  beast::flat_buffer buffer;
  http::response<http::string_body> response;
  http::read(socket, buffer, response);
  return response;
}

TEST(HttpSession, ServesFilesWithTheirTypeAndRefusesTheRest) {
  WebRoot web;
  WebGateway gateway("web: {enabled: true, port: 0, root: '" + web.root.string() + "'}\n");
  const std::uint16_t port = gateway.web_port();

  auto index = get(port, "/");
  EXPECT_EQ(index.result(), http::status::ok);
  EXPECT_EQ(index[http::field::content_type], "text/html; charset=utf-8");
  EXPECT_EQ(index.body(), "<p>index</p>");
  auto js = get(port, "/js/app.js?v=1");
  EXPECT_EQ(js.result(), http::status::ok);
  EXPECT_EQ(js[http::field::content_type], "text/javascript; charset=utf-8");
  auto urdf = get(port, "/arm.urdf");
  EXPECT_EQ(urdf.result(), http::status::ok);
  EXPECT_EQ(urdf[http::field::content_type], "application/xml");
  EXPECT_NE(urdf.body().find("<robot"), std::string::npos);

  auto up = get(port, "/js/../../secret.html");
  EXPECT_EQ(up.result(), http::status::forbidden);
  EXPECT_NE(up.body().find("'..'"), std::string::npos) << up.body();
  auto missing = get(port, "/nothing.html");
  EXPECT_EQ(missing.result(), http::status::not_found);
  EXPECT_NE(missing.body().find("/nothing.html: no such file"), std::string::npos)
      << missing.body();
  EXPECT_EQ(missing[http::field::content_type], "text/plain; charset=utf-8");
  EXPECT_EQ(get(port, "/notes.txt").result(), http::status::not_found);
  EXPECT_EQ(get(port, "/link.html").result(), http::status::not_found)
      << "a symbolic link out of the root is not followed out";
  EXPECT_EQ(get(port, "/api").result(), http::status::upgrade_required);
}

// Connections that never upgrade are bounded too: past the cap a client is told 503.
TEST(HttpSession, PastTheConnectionLimitAnHttpClientIsToldServiceUnavailable) {
  WebGateway gateway(std::string(kWebOn) + "limits: {max_connections: 1}\n");
  asio::io_context io;
  tcp::socket idle(io);
  idle.connect(tcp::endpoint(asio::ip::address_v4::loopback(), gateway.web_port()));
  // Accepted first: the kernel queues connections in order.
  const auto busy = get(gateway.web_port(), "/");
  EXPECT_EQ(busy.result(), http::status::service_unavailable);
  EXPECT_NE(busy.body().find("limits.max_connections"), std::string::npos) << busy.body();
  EXPECT_EQ(busy["X-Frame-Options"], "DENY") << "the security headers on a refusal too";
  idle.close();
  // Served again once the idle session has ended (the server sees its end soon, not at once).
  http::status again = http::status::service_unavailable;
  for (int i = 0; i < 100 && again == http::status::service_unavailable; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    again = get(gateway.web_port(), "/").result();
  }
  EXPECT_EQ(again, http::status::ok);
}

// --- Who may use the web port (web_access.hpp): Host, Origin, headers

// GET `target` with this Host header (none: no header at all) over HTTP/1.1.
http::response<http::string_body> get_with_host(std::uint16_t port, const std::string& target,
                                                const std::optional<std::string>& host) {
  asio::io_context io;
  tcp::socket socket(io);
  socket.connect(tcp::endpoint(asio::ip::address_v4::loopback(), port));
  bound_reads(socket);
  http::request<http::empty_body> request(http::verb::get, target, 11);
  if (host) request.set(http::field::host, *host);
  http::write(socket, request);
  beast::flat_buffer buffer;
  http::response<http::string_body> response;
  http::read(socket, buffer, response);
  return response;
}

// The answer to a WebSocket upgrade of /api with this Host and Origin (none: no header), as a
// browser asks for it: 101 when served, else the refusal (its body says why).
http::response<http::string_body> upgrade(std::uint16_t port, const std::string& host,
                                          const std::optional<std::string>& origin) {
  asio::io_context io;
  tcp::socket socket(io);
  socket.connect(tcp::endpoint(asio::ip::address_v4::loopback(), port));
  bound_reads(socket);
  http::request<http::empty_body> request(http::verb::get, std::string(kWebSocketTarget), 11);
  request.set(http::field::host, host);
  request.set(http::field::upgrade, "websocket");
  request.set(http::field::connection, "Upgrade");
  request.set(http::field::sec_websocket_key, "dGhlIHNhbXBsZSBub25jZQ==");
  request.set(http::field::sec_websocket_version, "13");
  if (origin) request.set(http::field::origin, *origin);
  http::write(socket, request);
  beast::flat_buffer buffer;
  http::response_parser<http::string_body> parser;
  parser.skip(false);
  http::read_header(socket, buffer, parser);
  // A 101 has no body to read; a refusal's body is the reason.
  if (parser.get().result() != http::status::switching_protocols)
    http::read(socket, buffer, parser);
  return parser.release();
}

std::string at_port(const std::string& host, std::uint16_t port) {
  return host + ":" + std::to_string(port);
}

TEST(WebAccess, AnUpgradeFromAnotherSitesPageIsRefused403AndNoJobRuns) {
  WebGateway gateway(kWebOn);
  const std::uint16_t port = gateway.web_port();
  const std::string host = at_port("127.0.0.1", port);
  for (const std::string& origin :
       {std::string("http://evil.example"), std::string("https://evil.example"),
        "http://127.0.0.1:" + std::to_string(port + 1), std::string("null"),
        "https://127.0.0.1:" + std::to_string(port)}) {
    const auto refused = upgrade(port, host, origin);
    EXPECT_EQ(refused.result(), http::status::forbidden) << origin;
    EXPECT_NE(refused.body().find("web.allowed_origins"), std::string::npos) << refused.body();
    EXPECT_NE(refused.body().find(origin), std::string::npos) << refused.body();
  }
  // What the page could have sent never reached the dispatcher: the gateway has no job.
  WsClient own(port);
  ASSERT_TRUE(own.hello().has_welcome());
  v1::ClientMessage list;
  list.set_request_id(7);
  list.mutable_list_jobs()->set_include_finished(true);
  own.send(list);
  const v1::ServerMessage jobs =
      own.read_until([](const v1::ServerMessage& m) { return m.request_id() == 7; });
  ASSERT_TRUE(jobs.has_job_list()) << jobs.DebugString();
  EXPECT_EQ(jobs.job_list().jobs_size(), 0);
}

TEST(WebAccess, ThePagesOwnOriginInEachLoopbackSpellingAndNoOriginAreServed) {
  WebGateway gateway(kWebOn);
  const std::uint16_t port = gateway.web_port();
  for (const std::string origin : {"127.0.0.1", "localhost", "LOCALHOST", "127.0.0.2", "[::1]"}) {
    EXPECT_EQ(upgrade(port, at_port("127.0.0.1", port), "http://" + at_port(origin, port)).result(),
              http::status::switching_protocols)
        << origin;
  }
  EXPECT_EQ(upgrade(port, at_port("localhost", port), std::nullopt).result(),
            http::status::switching_protocols)
      << "a client that is no browser sends no Origin";
}

TEST(WebAccess, AllowedOriginsAndHostsOpenTheWebPortToThoseNamed) {
  WebGateway gateway(
      std::string("web: {enabled: true, port: 0, allowed_origins: "
                  "['https://Dash.Lab.example', 'http://tools.example:8080'], "
                  "allowed_hosts: ['braccio.lab.example', 'arm.example:9000']}\n"));
  const std::uint16_t port = gateway.web_port();
  const std::string host = at_port("127.0.0.1", port);
  EXPECT_EQ(upgrade(port, host, "https://dash.lab.example").result(),
            http::status::switching_protocols);
  EXPECT_EQ(upgrade(port, host, "http://tools.example:8080").result(),
            http::status::switching_protocols);
  EXPECT_EQ(upgrade(port, host, "http://tools.example:8081").result(), http::status::forbidden);
  EXPECT_EQ(get_with_host(port, "/", "braccio.lab.example").result(), http::status::ok);
  EXPECT_EQ(get_with_host(port, "/", "braccio.lab.example:443").result(), http::status::ok);
  EXPECT_EQ(get_with_host(port, "/", "arm.example:9000").result(), http::status::ok);
  EXPECT_EQ(get_with_host(port, "/", "arm.example:9001").result(),
            http::status::misdirected_request);
  // A page served under an allowed host name is same-origin with it.
  EXPECT_EQ(upgrade(port, at_port("braccio.lab.example", port),
                    "http://" + at_port("braccio.lab.example", port))
                .result(),
            http::status::switching_protocols);
}

TEST(WebAccess, AForeignHostIsRefusedOnThePageAndTheApi) {
  WebGateway gateway(kWebOn);
  const std::uint16_t port = gateway.web_port();
  for (const std::string& host : {std::string("evil.example"), at_port("evil.example", port),
                                  std::string("127.0.0.1.evil.example")}) {
    const auto page = get_with_host(port, "/", host);
    EXPECT_EQ(page.result(), http::status::misdirected_request) << host;
    EXPECT_NE(page.body().find("Host '" + host + "'"), std::string::npos) << page.body();
    EXPECT_NE(page.body().find("web.allowed_hosts"), std::string::npos) << page.body();
    const auto api = upgrade(port, host, "http://" + host);
    EXPECT_EQ(api.result(), http::status::misdirected_request) << host;
  }
  EXPECT_EQ(get_with_host(port, "/", std::nullopt).result(), http::status::bad_request)
      << "HTTP/1.1 needs a Host";
  for (const std::string& host : {at_port("127.0.0.1", port), at_port("localhost", port),
                                  at_port("[::1]", port), std::string("127.0.0.1")}) {
    EXPECT_EQ(get_with_host(port, "/", host).result(), http::status::ok) << host;
  }
}

TEST(WebAccess, EveryResponseCarriesTheSecurityHeaders) {
  WebGateway gateway(kWebOn);
  const std::uint16_t port = gateway.web_port();
  for (const char* target : {"/", "/js/main.js", "/nothing.html", "/api"}) {
    const auto r = get(port, target);
    for (const WebHeader& h : kWebSecurityHeaders) {
      EXPECT_EQ(r[std::string(h.name)], std::string(h.value)) << target << ": " << h.name;
    }
  }
  const std::string csp(get(port, "/")["Content-Security-Policy"]);  // the response dies here
  EXPECT_NE(csp.find("frame-ancestors 'none'"), std::string::npos);
  EXPECT_NE(csp.find("connect-src 'self'"), std::string::npos);
  EXPECT_EQ(get_with_host(port, "/", "evil.example")["X-Frame-Options"], "DENY") << "a refusal too";
}

TEST(WebAccess, TheChecksAsFunctions) {
  WebAccess a;
  a.port = 7448;
  a.address = "127.0.0.1";
  EXPECT_FALSE(refuse_host(a, "", false, 10)) << "HTTP/1.0 without Host";
  EXPECT_TRUE(refuse_host(a, "", false, 11));
  EXPECT_TRUE(refuse_host(a, "exa mple", true, 11));
  EXPECT_TRUE(refuse_host(a, "[::1", true, 11));
  EXPECT_TRUE(refuse_host(a, "localhost:0", true, 11));
  EXPECT_TRUE(refuse_host(a, "localhost:99999", true, 11));
  EXPECT_FALSE(refuse_host(a, "192.168.1.20:7448", true, 11));
  EXPECT_FALSE(refuse_origin(a, "http://127.0.0.1:7448", true, "127.0.0.1:7448"));
  EXPECT_FALSE(refuse_origin(a, "http://localhost:7448", true, "127.0.0.1:7448"));
  EXPECT_TRUE(refuse_origin(a, "http://localhost", true, "localhost"));
  EXPECT_TRUE(refuse_origin(a, "http://localhost:7448/page", true, "localhost:7448"));
  EXPECT_TRUE(refuse_origin(a, "file://", true, "localhost:7448"));
  EXPECT_TRUE(refuse_origin(a, "http://192.168.1.20:7448", true, "127.0.0.1:7448"))
      << "another machine's page at the same port is another site";
  EXPECT_FALSE(refuse_origin(a, "http://192.168.1.20:7448", true, "192.168.1.20:7448"))
      << "the page as reached at this machine's address is its own";
  a.tls = true;
  EXPECT_TRUE(refuse_origin(a, "http://127.0.0.1:7448", true, "127.0.0.1:7448"))
      << "an http page may not use the wss API";
  a.port = 443;
  EXPECT_FALSE(refuse_origin(a, "https://localhost", true, "localhost"));
  std::string error;
  EXPECT_EQ(normalized_allowed_origin("HTTPS://Dash.Example:443", error), "https://dash.example");
  EXPECT_EQ(normalized_allowed_origin("https://dash.example/", error), "");
  EXPECT_NE(error.find("no path"), std::string::npos) << error;
  EXPECT_EQ(normalized_allowed_origin("dash.example", error), "");
  EXPECT_EQ(normalized_allowed_host("Arm.Example:9000", error), "arm.example:9000");
  EXPECT_EQ(normalized_allowed_host("[::1]", error), "[::1]");
  EXPECT_EQ(normalized_allowed_host("http://arm.example", error), "");
  EXPECT_NE(error.find("no scheme"), std::string::npos) << error;
}

TEST(HttpSession, AMissingRootIsA404ThatSaysSo) {
  const StaticLookup r = lookup_static_file("/nonexistent/braccio-web", "/index.html");
  EXPECT_EQ(r.status, http::status::not_found);
  EXPECT_NE(r.error.find("web.root"), std::string::npos) << r.error;
}

TEST(HttpSession, ContentTypes) {
  EXPECT_EQ(web_content_type("a.css"), "text/css; charset=utf-8");
  EXPECT_EQ(web_content_type("a.json"), "application/json");
  EXPECT_EQ(web_content_type("a.png"), "image/png");
  EXPECT_EQ(web_content_type("a.svg"), "image/svg+xml");
  EXPECT_EQ(web_content_type("a.urdf"), "application/xml");
  EXPECT_EQ(web_content_type("a.yaml"), "");
  EXPECT_EQ(web_content_type("html"), "");
}

// --- The config's web section

void expect_config_error(const std::string& yaml, const std::string& key,
                         const std::string& words) {
  try {
    parse_config(yaml, kConfigDir);
    ADD_FAILURE() << "accepted: " << yaml;
  } catch (const ConfigError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find(key), std::string::npos) << m;
    EXPECT_NE(m.find(words), std::string::npos) << m;
  }
}

TEST(WebConfig, DefaultsAreOffOnLoopbackWithTheRepositorysPage) {
  const Config c = parse_config("", kConfigDir);
  EXPECT_FALSE(c.web.enabled);
  EXPECT_EQ(c.web.address, "127.0.0.1");
  EXPECT_EQ(c.web.port, 7448);
  EXPECT_EQ(c.web.root, braccio::build_paths::web_root());
}

TEST(WebConfig, KeysAreReadAndTheRootIsRelativeToTheFile) {
  const Config c =
      parse_config("web: {enabled: true, address: '::1', port: 0, root: ../../web}", kConfigDir);
  EXPECT_TRUE(c.web.enabled);
  EXPECT_EQ(c.web.address, "::1");
  EXPECT_EQ(c.web.port, 0);
  EXPECT_EQ(c.web.root, (kConfigDir / "../../web").lexically_normal());
}

TEST(WebConfig, ErrorsNameTheKey) {
  expect_config_error("web: {enable: true}", "web.enable", "is not a key here");
  expect_config_error("web: {port: 70000}", "web.port", "65535");
  expect_config_error("web: {address: localhost}", "web.address", "not an IP address");
  expect_config_error("web: {enabled: maybe}", "web.enabled", "");
  expect_config_error("web: {root: ''}", "web.root", "must name a directory");
  expect_config_error("web: 3", "web", "expected a mapping");
  expect_config_error("web: {allowed_origins: 'http://a.example'}", "web.allowed_origins",
                      "expected a list");
  expect_config_error("web: {allowed_origins: ['http://a.example/x']}", "web.allowed_origins[0]",
                      "not an origin");
  expect_config_error("web: {allowed_hosts: [a.example, 'a b']}", "web.allowed_hosts[1]",
                      "not a host");
}

}  // namespace
}  // namespace braccio::gateway
