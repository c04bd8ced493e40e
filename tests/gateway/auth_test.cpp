// Roles, tokens and the brake on guessing (auth.hpp), against a real Server on real sockets.
#include <utility>

#include "braccio/server/auth.hpp"

#include <gtest/gtest.h>
#include <sys/socket.h>
#include <sys/time.h>

#include <spdlog/sinks/ringbuffer_sink.h>
#include <spdlog/spdlog.h>

#include <boost/asio.hpp>
#include <chrono>
#include <deque>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "braccio/api/wire_frame.hpp"
#include "braccio/common/build_paths.hpp"
#include "braccio/server/config.hpp"
#include "braccio/server/dispatcher.hpp"
#include "braccio/server/server.hpp"
#include "fake_backend.hpp"

namespace braccio::gateway {
namespace {

namespace asio = boost::asio;
using asio::ip::tcp;
using namespace std::chrono_literals;

const model::ArmModel& arm() {
  static const model::ArmModel m = model::ArmModel::load(braccio::build_paths::urdf());
  return m;
}

AccessToken token(std::string name, Role role, const std::string& secret) {
  return AccessToken{std::move(name), role, sha256_of(secret)};
}

Config config_with_tokens() {
  Config c;
  c.port = 0;
  c.tokens = {token("watcher", Role::kObserver, "look-only"),
              token("alice", Role::kOperator, "alice-secret"),
              token("bob", Role::kOperator, "bob-secret"),
              token("root", Role::kAdmin, "root-secret")};
  return c;
}

// A Server on the test's backend, its io thread running.
class Gateway {
 public:
  explicit Gateway(const Config& config) : server_(io_, config, arm(), backend_) {
    server_.start();
    runner_ = std::thread([this] { io_.run(); });
  }
  ~Gateway() {
    asio::post(io_, [this] { server_.shutdown("test over"); });
    runner_.join();
  }
  std::uint16_t port() const { return server_.port(); }

 private:
  asio::io_context io_;
  // At home: a job planned from all zeros would start outside the servos' ranges.
  test_support::FakeBackend backend_{{}, model::ServoDegrees{90, 90, 90, 90, 90, 73}};
  Server server_;
  std::thread runner_;
};

// One raw TCP client: whole messages in, whole messages out; a read gives up after 5 s.
class Connection {
 public:
  explicit Connection(std::uint16_t port, long read_timeout_s = 5) : socket_(io_) {
    socket_.connect(tcp::endpoint(asio::ip::address_v4::loopback(), port));
    timeval tv{read_timeout_s, 0};
    setsockopt(socket_.native_handle(), SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  }

  void send(const v1::ClientMessage& m) {
    asio::write(socket_, asio::buffer(encode_wire_frame(m)));
  }

  /// The next message, or nothing once the server has closed the connection (or 5 s passed).
  std::optional<v1::ServerMessage> read() {
    std::array<char, 8192> buffer{};
    while (messages_.empty()) {
      boost::system::error_code ec;
      const std::size_t n = socket_.read_some(asio::buffer(buffer), ec);
      if (ec) return std::nullopt;
      std::string_view data(buffer.data(), n);
      while (!data.empty() && decoder_.next(data) == WireFrameDecoder::Status::kFrame) {
        messages_.emplace_back();
        messages_.back().ParseFromString(decoder_.body());
      }
    }
    v1::ServerMessage m = std::move(messages_.front());
    messages_.pop_front();
    return m;
  }

  /// Sends `m` with the next request id; its answer (pushed messages skipped).
  v1::ServerMessage call(v1::ClientMessage m) {
    m.set_request_id(++last_id_);
    send(m);
    while (std::optional<v1::ServerMessage> r = read()) {
      if (r->request_id() == last_id_) return *r;
    }
    ADD_FAILURE() << "request " << last_id_ << " was not answered";
    return {};
  }

  v1::ServerMessage hello(const std::string& secret, const std::string& client_name = "test") {
    v1::ClientMessage m;
    m.mutable_hello()->set_protocol_version(1);
    m.mutable_hello()->set_client_name(client_name);
    m.mutable_hello()->set_token(secret);
    return call(m);
  }

 private:
  asio::io_context io_;
  tcp::socket socket_;
  WireFrameDecoder decoder_{64 << 20};
  std::deque<v1::ServerMessage> messages_;
  std::uint64_t last_id_ = 0;
};

v1::ClientMessage submit_move() {
  v1::ClientMessage m;
  v1::JointMove* move = m.mutable_submit_job()->mutable_spec()->mutable_joint_move();
  for (double deg : {90.0, 100.0, 80.0, 90.0, 90.0, 73.0}) move->add_servo_deg(deg);
  return m;
}
v1::ClientMessage cancel(std::uint64_t job_id) {
  v1::ClientMessage m;
  m.mutable_cancel_job()->set_job_id(job_id);
  return m;
}
v1::ClientMessage estop() {
  v1::ClientMessage m;
  m.mutable_estop()->set_reason("test");
  return m;
}
v1::ClientMessage reset_estop() {
  v1::ClientMessage m;
  m.mutable_reset_estop();
  return m;
}
v1::ClientMessage list_jobs() {
  v1::ClientMessage m;
  m.mutable_list_jobs()->set_include_finished(true);
  return m;
}
v1::ClientMessage ping() {
  v1::ClientMessage m;
  m.mutable_ping()->set_payload("p");
  return m;
}

void expect_denied(const v1::ServerMessage& r, const std::string& needs) {
  ASSERT_TRUE(r.has_error()) << r.DebugString();
  EXPECT_EQ(r.error().code(), v1::PERMISSION_DENIED) << r.DebugString();
  EXPECT_NE(r.error().message().find(needs), std::string::npos) << r.error().message();
}

// --- The pieces.

TEST(Auth, Sha256IsOpenSslsAndItsHexRoundTrips) {
  // FIPS 180-2's first example.
  EXPECT_EQ(hex_of(sha256_of("abc")),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  const TokenDigest d = sha256_of("x");
  EXPECT_EQ(digest_from_hex(hex_of(d)), d);
  std::string upper = hex_of(d);
  for (char& c : upper) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  EXPECT_EQ(digest_from_hex(upper), d);
  EXPECT_FALSE(digest_from_hex("abc"));
  EXPECT_FALSE(digest_from_hex(std::string(64, 'g')));
}

TEST(Auth, ATokenIsFoundByItsDigestAndOnlyByIt) {
  const std::vector<AccessToken> tokens = config_with_tokens().tokens;
  const AccessToken* alice = find_token(tokens, "alice-secret");
  ASSERT_NE(alice, nullptr);
  EXPECT_EQ(alice->name, "alice");
  EXPECT_EQ(find_token(tokens, "alice-secret "), nullptr);
  EXPECT_EQ(find_token(tokens, ""), nullptr);
  // The hash is not the token: sending the config's sha256 itself opens nothing.
  EXPECT_EQ(find_token(tokens, hex_of(sha256_of("alice-secret"))), nullptr);
}

TEST(HelloThrottle, TheDelayDoublesPerFailureUpToItsBoundAndIsForgotten) {
  HelloThrottle::Options o;
  o.first_delay = 100ms;
  o.max_delay = 400ms;
  o.forget_after = 10s;
  HelloThrottle t(o);
  const auto t0 = HelloThrottle::Clock::time_point{} + 1h;
  EXPECT_EQ(t.admit_at("10.0.0.1", t0), t0) << "no failure yet: at once";
  t.failed("10.0.0.1", t0);
  EXPECT_EQ(t.admit_at("10.0.0.1", t0), t0 + 100ms);
  // Another Hello from it meanwhile is checked at the same turn, never behind that one.
  EXPECT_EQ(t.admit_at("10.0.0.1", t0), t0 + 100ms);
  EXPECT_EQ(t.admit_at("10.0.0.2", t0), t0) << "another address is not slowed";
  t.failed("10.0.0.1", t0 + 200ms);
  t.failed("10.0.0.1", t0 + 200ms);
  t.failed("10.0.0.1", t0 + 200ms);  // four failures: 800 ms, bounded to 400
  EXPECT_EQ(t.admit_at("10.0.0.1", t0 + 200ms), t0 + 600ms);
  EXPECT_EQ(t.admit_at("10.0.0.1", t0 + 1h), t0 + 1h) << "forgotten after forget_after";
  t.failed("10.0.0.3", t0);
  t.succeeded("10.0.0.3");
  EXPECT_EQ(t.admit_at("10.0.0.3", t0), t0) << "the right token clears the address";
}

// The jam the issue found: each held Hello booked a turn further out, and a connection that
// closed kept its booking, so 100 wrong-and-close Hellos held the right token for 800 s.
TEST(HelloThrottle, HellosAskingForATurnBookNothingSoTheRightTokenWaitsAtMostTheMaximum) {
  HelloThrottle t;  // 250 ms doubling to 8 s
  const auto t0 = HelloThrottle::Clock::time_point{} + 1h;
  for (int i = 0; i < 6; ++i) t.failed("10.0.0.1", t0);
  for (int i = 0; i < 100; ++i) EXPECT_EQ(t.admit_at("10.0.0.1", t0 + 10ms), t0 + 8s);
  EXPECT_EQ(t.admit_at("10.0.0.1", t0 + 10ms), t0 + 8s);
  EXPECT_EQ(t.admit_at("10.0.0.1", t0 + 9s), t0 + 9s);
}

TEST(HelloThrottle, AFullTableForgetsTheAddressWithTheOldestFailure) {
  HelloThrottle::Options o;
  o.max_addresses = 3;
  HelloThrottle t(o);
  const auto t0 = HelloThrottle::Clock::time_point{} + 1h;
  for (int i = 0; i < 100; ++i) t.failed("10.0.0." + std::to_string(i), t0 + i * 1ms);
  EXPECT_EQ(t.addresses(), 3u);
  const auto now = t0 + 100ms;
  EXPECT_GT(t.admit_at("10.0.0.99", now), now) << "the newest are remembered";
  EXPECT_GT(t.admit_at("10.0.0.97", now), now);
  EXPECT_EQ(t.admit_at("10.0.0.96", now), now) << "the oldest were forgotten";
  EXPECT_EQ(t.admit_at("10.0.1.1", now), now) << "a new address shares nobody's back-off";
  // A failure again moves an address to the newest: 97 stays when another comes.
  t.failed("10.0.0.97", now);
  t.failed("10.0.0.200", now);
  EXPECT_GT(t.admit_at("10.0.0.97", now), now);
  EXPECT_EQ(t.admit_at("10.0.0.98", now), now);
}

TEST(Auth, HostOfAnAddressDropsThePort) {
  EXPECT_EQ(host_of("127.0.0.1:5000"), "127.0.0.1");
  EXPECT_EQ(host_of("::1:5000"), "::1");
}

// --- What each request needs: api.proto's needs_role, the one table of it.

const google::protobuf::OneofDescriptor& request_oneof() {
  return *v1::ClientMessage::descriptor()->FindOneofByName("body");
}

TEST(RequestRoles, EveryClientMessageBodyMemberSaysTheRoleItNeeds) {
  const google::protobuf::OneofDescriptor& body = request_oneof();
  ASSERT_GT(body.field_count(), 0);
  for (int i = 0; i < body.field_count(); ++i) {
    const google::protobuf::FieldDescriptor* field = body.field(i);
    EXPECT_TRUE(field->options().HasExtension(v1::needs_role))
        << "ClientMessage." << field->name()
        << " has no [(needs_role) = ...]: say which role the request needs "
           "(ROLE_UNSPECIFIED for none)";
  }
}

TEST(RequestRoles, TheDispatchersTableIsTheOptionForEveryRequest) {
  const google::protobuf::OneofDescriptor& body = request_oneof();
  const RequestTable& table = request_table();
  EXPECT_EQ(table.by_case.size(), static_cast<std::size_t>(body.field_count()));
  std::string names;
  for (int i = 0; i < body.field_count(); ++i) {
    const google::protobuf::FieldDescriptor* field = body.field(i);
    names += (i == 0 ? "" : ", ") + field->name();
    const auto row = table.by_case.find(field->number());
    ASSERT_NE(row, table.by_case.end()) << field->name();
    EXPECT_EQ(row->second.name, field->name());
    const v1::Role option = field->options().GetExtension(v1::needs_role);
    EXPECT_EQ(row->second.needs, from_wire(option)) << field->name();
    if (row->second.needs) {
      EXPECT_EQ(to_wire(*row->second.needs), option) << field->name();
    }
  }
  EXPECT_EQ(table.names, names);
  // Only Hello, which makes the role, needs none.
  EXPECT_FALSE(table.by_case.at(v1::ClientMessage::kHello).needs);
}

// The dashboard ranks roles by these numbers (web/js/main.js), as the gateway by Role's.
TEST(RequestRoles, TheWireRolesNumbersRankTheRoles) {
  EXPECT_LT(v1::ROLE_UNSPECIFIED, to_wire(Role::kObserver));
  EXPECT_LT(to_wire(Role::kObserver), to_wire(Role::kOperator));
  EXPECT_LT(to_wire(Role::kOperator), to_wire(Role::kAdmin));
  for (Role r : {Role::kObserver, Role::kOperator, Role::kAdmin})
    EXPECT_EQ(from_wire(to_wire(r)), r);
  EXPECT_FALSE(from_wire(v1::ROLE_UNSPECIFIED));
}

// --- The config.

TEST(AuthConfig, TokensAreReadWithTheirRolesAndHashes) {
  const Config c = parse_config(
      "auth:\n  tokens:\n    - {name: alice, role: operator, sha256: " + hex_of(sha256_of("s")) +
          "}\n    - {name: eve, role: observer, sha256: " + hex_of(sha256_of("t")) + "}\n",
      ".");
  ASSERT_EQ(c.tokens.size(), 2u);
  EXPECT_EQ(c.tokens[0].name, "alice");
  EXPECT_EQ(c.tokens[0].role, Role::kOperator);
  EXPECT_EQ(c.tokens[0].sha256, sha256_of("s"));
  EXPECT_EQ(c.tokens[1].role, Role::kObserver);
}

void expect_config_error(const std::string& yaml, const std::string& key, const std::string& says) {
  try {
    parse_config(yaml, ".");
    ADD_FAILURE() << "accepted: " << yaml;
  } catch (const ConfigError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find(key), std::string::npos) << m;
    EXPECT_NE(m.find(says), std::string::npos) << m;
  }
}

TEST(AuthConfig, ABadTokenEntryIsRefusedNamingItsKey) {
  const std::string h = hex_of(sha256_of("s"));
  expect_config_error("auth: {tokens: [{name: a, role: boss, sha256: " + h + "}]}",
                      "auth.tokens[0].role", "observer, operator, admin");
  expect_config_error("auth: {tokens: [{name: a, role: admin, sha256: s3cret}]}",
                      "auth.tokens[0].sha256", "--hash-token");
  expect_config_error("auth: {tokens: [{name: a, role: admin, sha256: " + h +
                          "}, {name: a, role: observer, sha256: " + hex_of(sha256_of("t")) + "}]}",
                      "auth.tokens[1].name", "two tokens");
  expect_config_error("auth: {tokens: [{name: a, role: admin, sha256: " + h +
                          "}, {name: b, role: observer, sha256: " + h + "}]}",
                      "auth.tokens[1].sha256", "same hash");
  expect_config_error("auth: {tokens: [{name: a, role: admin}]}", "auth.tokens[0].sha256",
                      "missing");
  expect_config_error("auth: {tokens: [{name: 'a b', role: admin, sha256: " + h + "}]}",
                      "auth.tokens[0].name", "no spaces");
  expect_config_error("auth: {token: x, tokens: [{name: a, role: admin, sha256: " + h + "}]}",
                      "auth.token", "not both");
}

TEST(AuthConfig, TheDeprecatedSingleTokenIsOneAdminNamedAdmin) {
  const Config c = parse_config("auth: {token: sesame}\n", ".");
  ASSERT_EQ(c.tokens.size(), 1u);
  EXPECT_EQ(c.tokens[0].name, "admin");
  EXPECT_EQ(c.tokens[0].role, Role::kAdmin);
  EXPECT_EQ(c.tokens[0].sha256, sha256_of("sesame"));
}

// --- The rules, through a real Server.

TEST(AuthServer, WelcomeSaysTheSessionsRoleAndIdentity) {
  Gateway g(config_with_tokens());
  Connection c(g.port());
  const v1::ServerMessage w = c.hello("alice-secret", "a script calling itself root");
  ASSERT_TRUE(w.has_welcome()) << w.DebugString();
  EXPECT_EQ(w.welcome().role(), v1::ROLE_OPERATOR);
  EXPECT_EQ(w.welcome().identity(), "alice");
}

TEST(AuthServer, AnObserverWatchesButMayNotMoveNorStopNorReset) {
  Gateway g(config_with_tokens());
  Connection c(g.port());
  ASSERT_EQ(c.hello("look-only").welcome().role(), v1::ROLE_OBSERVER);
  EXPECT_TRUE(c.call(ping()).has_pong());
  EXPECT_TRUE(c.call(list_jobs()).has_job_list());
  v1::ClientMessage subscribe;
  subscribe.mutable_subscribe()->set_rate_hz(1);
  EXPECT_TRUE(c.call(subscribe).has_ack());
  expect_denied(c.call(submit_move()), "submit_job needs the operator role");
  expect_denied(c.call(estop()), "estop needs the operator role");
  expect_denied(c.call(reset_estop()), "reset_estop needs the admin role");
  expect_denied(c.call(cancel(1)), "operator");
}

// Every request (each body member, empty) from a session of each role: refused, naming the
// request and the role, exactly where the role is under the member's needs_role.
TEST(AuthServer, EveryRequestIsRefusedWhereTheRoleIsUnderItsNeedsRoleAndOnlyThere) {
  Gateway g(config_with_tokens());
  struct Who {
    const char* secret;
    const char* identity;
    Role role;
  };
  for (const Who who :
       {Who{"look-only", "watcher", Role::kObserver}, Who{"alice-secret", "alice", Role::kOperator},
        Who{"root-secret", "root", Role::kAdmin}}) {
    Connection c(g.port());
    ASSERT_TRUE(c.hello(who.secret).has_welcome()) << who.identity;
    const google::protobuf::OneofDescriptor& body = request_oneof();
    for (int i = 0; i < body.field_count(); ++i) {
      const google::protobuf::FieldDescriptor* field = body.field(i);
      const std::optional<Role> needs = from_wire(field->options().GetExtension(v1::needs_role));
      if (!needs) continue;  // Hello: another one would start the session again
      v1::ClientMessage m;
      m.GetReflection()->MutableMessage(&m, field);
      const v1::ServerMessage r = c.call(m);
      if (who.role < *needs) {
        ASSERT_TRUE(r.has_error()) << field->name() << " by " << who.identity;
        EXPECT_EQ(r.error().code(), v1::PERMISSION_DENIED);
        EXPECT_EQ(r.error().message(), field->name() + " needs the " +
                                           std::string(role_name(*needs)) +
                                           " role; this session is '" + who.identity + "', " +
                                           std::string(role_name(who.role)));
      } else {
        EXPECT_FALSE(r.has_error() && r.error().code() == v1::PERMISSION_DENIED)
            << field->name() << " by " << who.identity << ": " << r.DebugString();
      }
    }
  }
}

TEST(AuthServer, TheRecordNamesTheTokenNotTheClientsOwnName) {
  Gateway g(config_with_tokens());
  Connection c(g.port());
  ASSERT_TRUE(c.hello("alice-secret", "root").has_welcome());
  const v1::ServerMessage reply = c.call(submit_move());
  ASSERT_TRUE(reply.has_submit_job_reply()) << reply.DebugString();
  ASSERT_NE(reply.submit_job_reply().job_id(), 0u) << reply.DebugString();
  v1::ClientMessage get;
  get.mutable_get_job()->set_job_id(reply.submit_job_reply().job_id());
  const v1::ServerMessage job = c.call(get);
  EXPECT_EQ(job.job().submitted_by(), "alice") << job.DebugString();
}

TEST(AuthServer, AnOperatorCancelsItsOwnJobsOnlyAndAnAdminAnyones) {
  Gateway g(config_with_tokens());
  Connection alice(g.port()), bob(g.port()), root(g.port());
  ASSERT_TRUE(alice.hello("alice-secret").has_welcome());
  ASSERT_TRUE(bob.hello("bob-secret", "alice").has_welcome());  // its own name proves nothing
  ASSERT_TRUE(root.hello("root-secret").has_welcome());
  const std::uint64_t first = alice.call(submit_move()).submit_job_reply().job_id();
  const std::uint64_t second = alice.call(submit_move()).submit_job_reply().job_id();
  ASSERT_NE(first, 0u);
  ASSERT_NE(second, 0u);
  expect_denied(bob.call(cancel(first)), "submitted by 'alice'");
  const v1::ServerMessage own = alice.call(cancel(first));
  ASSERT_TRUE(own.has_job()) << own.DebugString();
  EXPECT_EQ(own.job().state(), v1::JOB_STATE_CANCELLED);
  const v1::ServerMessage any = root.call(cancel(second));
  ASSERT_TRUE(any.has_job()) << any.DebugString();
  EXPECT_EQ(any.job().state(), v1::JOB_STATE_CANCELLED);
  // An unknown id is still the engine's answer, not a permission's.
  EXPECT_EQ(bob.call(cancel(999)).error().code(), v1::JOB_NOT_FOUND);
}

TEST(AuthServer, AnOperatorsEstopIsAlwaysAcceptedAndOnlyAnAdminResetsIt) {
  Gateway g(config_with_tokens());
  Connection alice(g.port()), root(g.port());
  ASSERT_TRUE(alice.hello("alice-secret").has_welcome());
  ASSERT_TRUE(root.hello("root-secret").has_welcome());
  ASSERT_NE(alice.call(submit_move()).submit_job_reply().job_id(), 0u);
  EXPECT_TRUE(alice.call(estop()).has_ack());
  EXPECT_TRUE(alice.call(estop()).has_ack()) << "a second e-stop while stopped is accepted too";
  expect_denied(alice.call(reset_estop()), "reset_estop needs the admin role");
  EXPECT_TRUE(root.call(reset_estop()).has_ack());
}

TEST(AuthServer, AWrongTokenIsAnErrorThenAGoodbyeAndTheConnectionCloses) {
  Gateway g(config_with_tokens());
  for (const char* wrong : {"", "alice-secret ", "ALICE-SECRET"}) {
    Connection c(g.port());
    const v1::ServerMessage refused = c.hello(wrong);
    ASSERT_TRUE(refused.has_error()) << refused.DebugString();
    EXPECT_EQ(refused.error().code(), v1::UNAUTHENTICATED);
    EXPECT_EQ(refused.error().field(), "hello.token");
    const std::optional<v1::ServerMessage> goodbye = c.read();
    ASSERT_TRUE(goodbye && goodbye->has_goodbye()) << "'" << wrong << "'";
    EXPECT_EQ(goodbye->goodbye().reason().code(), v1::UNAUTHENTICATED);
    EXPECT_FALSE(c.read()) << "closed after the Goodbye";
  }
}

TEST(AuthServer, WrongTokensFromOneAddressAreAnsweredEverMoreSlowlyWithoutStallingOthers) {
  Gateway g(config_with_tokens());
  Connection watcher(g.port());  // welcomed before any failure
  ASSERT_TRUE(watcher.hello("look-only").has_welcome());
  const auto hello_took = [&](const std::string& secret) {
    Connection c(g.port());
    const auto start = std::chrono::steady_clock::now();
    const v1::ServerMessage answer = c.hello(secret);
    return std::make_pair(answer, std::chrono::steady_clock::now() - start);
  };
  // Delays 0, 0.25, 0.5, then 1 s before the fourth Hello is even looked at.
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(hello_took("guess").first.error().code(), v1::UNAUTHENTICATED);
  }
  std::thread slow_guess([&] {
    const auto [answer, took] = hello_took("guess");
    EXPECT_EQ(answer.error().code(), v1::UNAUTHENTICATED);
    EXPECT_GE(took, 900ms) << "the fourth wrong Hello was not slowed down";
  });
  std::this_thread::sleep_for(100ms);  // the fourth Hello is held now
  // The io thread does not sleep meanwhile: a welcomed session is answered at once.
  const auto start = std::chrono::steady_clock::now();
  EXPECT_TRUE(watcher.call(ping()).has_pong());
  EXPECT_LT(std::chrono::steady_clock::now() - start, 500ms);
  slow_guess.join();
  // The right token from that address waits its turn too (so timing tells a guesser nothing),
  // then is welcomed; the requests sent behind the held Hello are answered after it, in order.
  Connection c(g.port());
  v1::ClientMessage hello;
  hello.set_request_id(1);
  hello.mutable_hello()->set_protocol_version(1);
  hello.mutable_hello()->set_token("alice-secret");
  v1::ClientMessage p = ping();
  p.set_request_id(2);
  const auto held_from = std::chrono::steady_clock::now();
  c.send(hello);
  c.send(p);
  const std::optional<v1::ServerMessage> welcome = c.read();
  ASSERT_TRUE(welcome && welcome->has_welcome()) << (welcome ? welcome->DebugString() : "");
  EXPECT_GE(std::chrono::steady_clock::now() - held_from, 1500ms);
  const std::optional<v1::ServerMessage> pong = c.read();
  ASSERT_TRUE(pong && pong->has_pong());
  EXPECT_EQ(pong->request_id(), 2u);
}

// 6 wrong guesses, then 100 connections that send a wrong Hello and close at once: the right
// token from the same address is welcomed within the back-off's maximum (8 s), not after the
// 800 s of bookings the throttle used to keep for them.
TEST(AuthServer, WrongAndClosedHellosDoNotHoldTheRightTokenPastTheMaximumBackOff) {
  Gateway g(config_with_tokens());
  std::vector<std::unique_ptr<Connection>> guesses;
  v1::ClientMessage wrong;
  wrong.set_request_id(1);
  wrong.mutable_hello()->set_protocol_version(1);
  wrong.mutable_hello()->set_token("guess");
  for (int i = 0; i < 6; ++i) {
    guesses.push_back(std::make_unique<Connection>(g.port()));
    guesses.back()->send(wrong);
  }
  for (auto& c : guesses) {
    const std::optional<v1::ServerMessage> refused = c->read();
    ASSERT_TRUE(refused && refused->has_error());
    EXPECT_EQ(refused->error().code(), v1::UNAUTHENTICATED);
  }
  for (int i = 0; i < 100; ++i) Connection(g.port()).send(wrong);
  Connection right(g.port(), 12);
  const auto start = std::chrono::steady_clock::now();
  const v1::ServerMessage welcome = right.hello("alice-secret");
  const auto took = std::chrono::steady_clock::now() - start;
  ASSERT_TRUE(welcome.has_welcome()) << welcome.DebugString();
  EXPECT_LE(took, 8500ms);
}

// A real arm (a serial device) with no token refuses to start, naming both ways out; with
// auth.open: true it starts, and says at every start who may move it.
TEST(AuthConfig, ARealArmWithoutTokensStartsOnlyWhenTheConfigSaysItIsOpen) {
  const std::string board = "backend: {kind: mega, mega: {device: /dev/ttyACM0}}\n";
  try {
    parse_config(board, ".", "arm.yaml");
    ADD_FAILURE() << "a real arm with no token was accepted";
  } catch (const ConfigError& e) {
    const std::string m = e.what();
    EXPECT_EQ(m.rfind("arm.yaml: auth.tokens: ", 0), 0u) << m;
    EXPECT_NE(m.find("auth.open: true"), std::string::npos) << m;
  }
  EXPECT_THROW(parse_config(board + "auth: {token: ''}\n", "."), ConfigError);
  EXPECT_TRUE(parse_config(board + "auth: {open: true}\n", ".").auth_open);
  EXPECT_NO_THROW(parse_config(board + "auth: {tokens: [{name: lab, role: admin, sha256: " +
                                   hex_of(sha256_of("s")) + "}]}\n",
                               "."));
  // Simulators stay open on loopback.
  EXPECT_NO_THROW(parse_config("backend: {kind: mega, mega: {emulator: {}}}\n", "."));
  EXPECT_NO_THROW(parse_config("", "."));
  const std::filesystem::path shipped = braccio::build_paths::urdf().parent_path() / "config";
  for (const char* name : {"twin.yaml", "twin-max.yaml", "mega-sim.yaml", "mega-physics.yaml"})
    EXPECT_NO_THROW(load_config(shipped / name)) << name;
  try {
    load_config(shipped / "mega.yaml");
    ADD_FAILURE() << "the shipped mega.yaml starts open";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("auth.tokens"), std::string::npos) << e.what();
  }

  Config open = parse_config(board + "auth: {open: true}\nlisten: {port: 0}\n", ".");
  auto sink = std::make_shared<spdlog::sinks::ringbuffer_sink_mt>(16);
  const auto before = spdlog::default_logger();
  spdlog::set_default_logger(std::make_shared<spdlog::logger>("test", sink));
  {
    asio::io_context io;
    test_support::FakeBackend backend;
    Server server(io, open, arm(), backend);
  }
  spdlog::set_default_logger(before);
  std::string logged;
  for (const std::string& line : sink->last_formatted()) logged += line;
  EXPECT_NE(logged.find("auth.open: true and no token on a real arm (/dev/ttyACM0)"),
            std::string::npos)
      << logged;
}

TEST(AuthServer, AGatewayWithoutTokensRefusesToListenBeyondTheLoopback) {
  for (const char* address : {"0.0.0.0", "::"}) {
    Config open;
    open.port = 0;
    open.listen_address = address;
    asio::io_context io;
    test_support::FakeBackend backend;
    try {
      Server server(io, open, arm(), backend);
      ADD_FAILURE() << "an open gateway listened on " << address;
    } catch (const std::runtime_error& e) {
      const std::string m = e.what();
      EXPECT_NE(m.find("listen.address"), std::string::npos) << m;
      EXPECT_NE(m.find("auth.tokens"), std::string::npos) << m;
    }
  }
  Config web = Config{};
  web.port = 0;
  web.web.enabled = true;
  web.web.port = 0;
  web.web.address = "0.0.0.0";
  asio::io_context io;
  test_support::FakeBackend backend;
  EXPECT_THROW(Server(io, web, arm(), backend), std::runtime_error) << "web.address too";
  // With a token it serves the network.
  Config guarded = config_with_tokens();
  guarded.listen_address = "0.0.0.0";
  EXPECT_NO_THROW(Server(io, guarded, arm(), backend));
}

TEST(AuthServer, AGatewayWithoutTokensWelcomesEveryoneAsAdminByTheirName) {
  Config open;
  open.port = 0;
  Gateway g(open);
  Connection c(g.port());
  const v1::ServerMessage w = c.hello("", "bench");
  ASSERT_TRUE(w.has_welcome());
  EXPECT_EQ(w.welcome().role(), v1::ROLE_ADMIN);
  EXPECT_EQ(w.welcome().identity(), "bench");
}

}  // namespace
}  // namespace braccio::gateway
