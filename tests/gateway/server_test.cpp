#include <utility>

#include "braccio/server/server.hpp"

#include <gtest/gtest.h>

#include <array>
#include <boost/asio.hpp>
#include <chrono>
#include <deque>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

#include <sys/socket.h>
#include <sys/time.h>

#include "braccio/api/wire_frame.hpp"
#include "braccio/common/build_paths.hpp"
#include "braccio/jobs/supervision.hpp"
#include "braccio/server/auth.hpp"
#include "fake_backend.hpp"
#include "read_until_closed.hpp"

namespace braccio::gateway {
namespace {

const model::ArmModel& arm() {
  static const model::ArmModel m = model::ArmModel::load(braccio::build_paths::urdf());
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

// --- InjectFault: the dispatcher's checks, against a real Server on real sockets ------------

// The fake backend with faults on demand: it makes the kinds it is given and keeps what it was
// asked, so that a test sees what the dispatcher handed on.
class FaultingBackend final : public Backend {
 public:
  explicit FaultingBackend(std::vector<FaultInjection::Kind> makes) : makes_(std::move(makes)) {
    fake_.set_objects({ObjectReport{"ball", Eigen::Isometry3d::Identity(), ObjectGrasp::kFree},
                       ObjectReport{"box", Eigen::Isometry3d::Identity(), ObjectGrasp::kFree}});
  }
  BackendKind kind() const override { return fake_.kind(); }
  std::string description() const override { return fake_.description(); }
  BackendCapabilities capabilities() const override { return fake_.capabilities(); }
  std::vector<std::string> object_names() const override { return fake_.object_names(); }
  double servo_frame_s() const override { return fake_.servo_frame_s(); }
  void start(StateCallback on_state) override { fake_.start(std::move(on_state)); }
  void stop() override { fake_.stop(); }
  void push(const std::vector<Setpoint>& setpoints) override { fake_.push(setpoints); }
  void hold() override { fake_.hold(); }
  std::size_t queued() const override { return fake_.queued(); }
  model::ServoDegrees last_commanded() const override { return fake_.last_commanded(); }
  BackendState latest() const override { return fake_.latest(); }
  std::vector<FaultInjection::Kind> injectable_faults() const override { return makes_; }
  std::optional<std::string> inject_fault(const FaultInjection& fault) override {
    std::lock_guard lock(mutex_);
    injected_.push_back(fault);
    return refusal_;
  }

  std::vector<FaultInjection> injected() const {
    std::lock_guard lock(mutex_);
    return injected_;
  }
  void refuse_with(std::string why) { refusal_ = std::move(why); }

 private:
  test_support::FakeBackend fake_{{}, model::ServoDegrees{90, 90, 90, 90, 90, 73}};
  std::vector<FaultInjection::Kind> makes_;
  mutable std::mutex mutex_;
  std::vector<FaultInjection> injected_;
  std::optional<std::string> refusal_;
};

const std::vector<FaultInjection::Kind> kEveryFault{
    FaultInjection::Kind::kLinkSilence, FaultInjection::Kind::kLinkNoise,
    FaultInjection::Kind::kServoStall, FaultInjection::Kind::kObjectSlip,
    FaultInjection::Kind::kClear};

class FaultGateway {
 public:
  FaultGateway(Config config, std::vector<FaultInjection::Kind> makes)
      : config_(std::move(config)),
        backend_(std::move(makes)),
        server_(io_, config_, arm(), backend_) {
    server_.start();
    runner_ = std::thread([this] { io_.run(); });
  }
  ~FaultGateway() {
    boost::asio::post(io_, [this] { server_.shutdown("test over"); });
    runner_.join();
  }
  std::uint16_t port() const { return server_.port(); }
  FaultingBackend& backend() { return backend_; }

 private:
  boost::asio::io_context io_;
  Config config_;
  FaultingBackend backend_;
  Server server_;
  std::thread runner_;
};

// One client: each call sends a request and returns its answer (pushed messages skipped).
class Caller {
 public:
  explicit Caller(std::uint16_t port, const std::string& token = {}) : socket_(io_) {
    socket_.connect(boost::asio::ip::tcp::endpoint(boost::asio::ip::address_v4::loopback(), port));
    timeval tv{5, 0};
    setsockopt(socket_.native_handle(), SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
    v1::ClientMessage hello;
    hello.mutable_hello()->set_protocol_version(1);
    hello.mutable_hello()->set_token(token);
    welcome_ = call(hello);
  }
  const v1::ServerMessage& welcome() const { return welcome_; }

  v1::ServerMessage call(v1::ClientMessage m) {
    m.set_request_id(++last_id_);
    boost::asio::write(socket_, boost::asio::buffer(encode_wire_frame(m)));
    std::array<char, 8192> buffer{};
    while (true) {
      while (!messages_.empty()) {
        v1::ServerMessage r = std::move(messages_.front());
        messages_.pop_front();
        if (r.request_id() == last_id_) return r;
      }
      boost::system::error_code ec;
      const std::size_t n = socket_.read_some(boost::asio::buffer(buffer), ec);
      if (ec) {
        ADD_FAILURE() << "request " << last_id_ << " was not answered: " << ec.message();
        return {};
      }
      std::string_view data(buffer.data(), n);
      while (!data.empty() && decoder_.next(data) == WireFrameDecoder::Status::kFrame) {
        messages_.emplace_back();
        messages_.back().ParseFromString(decoder_.body());
      }
    }
  }
  v1::ServerMessage inject(const v1::InjectFault& f) {
    v1::ClientMessage m;
    *m.mutable_inject_fault() = f;
    return call(m);
  }

 private:
  boost::asio::io_context io_;
  boost::asio::ip::tcp::socket socket_;
  WireFrameDecoder decoder_{64 << 20};
  std::deque<v1::ServerMessage> messages_;
  std::uint64_t last_id_ = 0;
  v1::ServerMessage welcome_;
};

Config faults_config(bool injection) {
  Config c;
  c.port = 0;
  c.faults.injection = injection;
  return c;
}

v1::InjectFault fault(v1::FaultKind kind) {
  v1::InjectFault f;
  f.set_kind(kind);
  return f;
}

void expect_error(const v1::ServerMessage& r, v1::ErrorCode code, const std::string& field,
                  const std::vector<std::string>& says) {
  ASSERT_TRUE(r.has_error()) << r.DebugString();
  EXPECT_EQ(r.error().code(), code) << r.error().message();
  EXPECT_EQ(r.error().field(), field) << r.error().message();
  for (const std::string& s : says)
    EXPECT_NE(r.error().message().find(s), std::string::npos)
        << r.error().message() << "\n(" << s << ")";
}

TEST(InjectFault, RefusedWhereTheConfigDoesNotEnableItAndWelcomeListsNone) {
  FaultGateway gw(faults_config(false), kEveryFault);
  Caller c(gw.port());
  EXPECT_EQ(c.welcome().welcome().capabilities().injectable_faults_size(), 0);
  v1::InjectFault stall = fault(v1::FAULT_KIND_SERVO_STALL);
  stall.set_channel("M2");
  expect_error(c.inject(stall), v1::FAULT_INJECTION_DISABLED, "", {"faults: {injection: true}"});
  EXPECT_TRUE(gw.backend().injected().empty());
}

TEST(InjectFault, EnabledWelcomeListsTheBackendsFaultsAndEachIsHandedOn) {
  FaultGateway gw(faults_config(true), kEveryFault);
  Caller c(gw.port());
  const auto& listed = c.welcome().welcome().capabilities().injectable_faults();
  ASSERT_EQ(listed.size(), 5);
  EXPECT_EQ(listed[0], v1::FAULT_KIND_LINK_SILENCE);
  EXPECT_EQ(listed[4], v1::FAULT_KIND_CLEAR);

  v1::InjectFault silence = fault(v1::FAULT_KIND_LINK_SILENCE);
  silence.set_duration_ms(800);
  EXPECT_TRUE(c.inject(silence).has_ack());
  v1::InjectFault noise = fault(v1::FAULT_KIND_LINK_NOISE);
  noise.set_corrupt_rate(0.02);
  noise.set_drop_rate(0.01);
  EXPECT_TRUE(c.inject(noise).has_ack());
  v1::InjectFault stall = fault(v1::FAULT_KIND_SERVO_STALL);
  stall.set_channel("M3");
  EXPECT_TRUE(c.inject(stall).has_ack());
  v1::InjectFault slip = fault(v1::FAULT_KIND_OBJECT_SLIP);
  slip.set_object("ball");
  slip.set_friction(0.05);
  EXPECT_TRUE(c.inject(slip).has_ack());
  EXPECT_TRUE(c.inject(fault(v1::FAULT_KIND_CLEAR)).has_ack());

  const std::vector<FaultInjection> got = gw.backend().injected();
  ASSERT_EQ(got.size(), 5u);
  EXPECT_EQ(got[0].kind, FaultInjection::Kind::kLinkSilence);
  EXPECT_DOUBLE_EQ(got[0].duration_s, 0.8);
  EXPECT_EQ(got[1].kind, FaultInjection::Kind::kLinkNoise);
  EXPECT_DOUBLE_EQ(got[1].corrupt_rate, 0.02);
  EXPECT_DOUBLE_EQ(got[1].drop_rate, 0.01);
  EXPECT_DOUBLE_EQ(got[1].duration_s, 0.0);  // until cleared
  EXPECT_EQ(got[2].kind, FaultInjection::Kind::kServoStall);
  EXPECT_EQ(got[2].servo_index, 2);
  EXPECT_EQ(got[3].kind, FaultInjection::Kind::kObjectSlip);
  EXPECT_EQ(got[3].object, "ball");
  EXPECT_DOUBLE_EQ(got[3].friction, 0.05);
  EXPECT_EQ(got[4].kind, FaultInjection::Kind::kClear);
}

TEST(InjectFault, EveryBadFieldIsInvalidArgumentNamingItAndItsRange) {
  FaultGateway gw(faults_config(true), kEveryFault);
  Caller c(gw.port());
  expect_error(c.inject(fault(v1::FAULT_KIND_UNSPECIFIED)), v1::INVALID_ARGUMENT,
               "inject_fault.kind", {"LINK_SILENCE", "CLEAR"});
  for (std::uint32_t ms : {0u, 60001u}) {
    v1::InjectFault f = fault(v1::FAULT_KIND_LINK_SILENCE);
    f.set_duration_ms(ms);
    expect_error(c.inject(f), v1::INVALID_ARGUMENT, "inject_fault.duration_ms", {"1..60000"});
  }
  for (double rate : {-0.01, 0.51, std::nan("")}) {
    v1::InjectFault f = fault(v1::FAULT_KIND_LINK_NOISE);
    f.set_corrupt_rate(rate);
    f.set_drop_rate(0.01);
    expect_error(c.inject(f), v1::INVALID_ARGUMENT, "inject_fault.corrupt_rate", {"0..0.5"});
    f.set_corrupt_rate(0.01);
    f.set_drop_rate(rate);
    expect_error(c.inject(f), v1::INVALID_ARGUMENT, "inject_fault.drop_rate", {"0..0.5"});
  }
  expect_error(c.inject(fault(v1::FAULT_KIND_LINK_NOISE)), v1::INVALID_ARGUMENT,
               "inject_fault.corrupt_rate", {"no noise"});
  for (const char* channel : {"", "M0", "M7", "m2", "M12", "2"}) {
    v1::InjectFault f = fault(v1::FAULT_KIND_SERVO_STALL);
    f.set_channel(channel);
    expect_error(c.inject(f), v1::INVALID_ARGUMENT, "inject_fault.channel", {"M1..M6"});
  }
  v1::InjectFault slip = fault(v1::FAULT_KIND_OBJECT_SLIP);
  slip.set_object("anvil");
  slip.set_friction(0.1);
  expect_error(c.inject(slip), v1::INVALID_ARGUMENT, "inject_fault.object",
               {"'anvil'", "ball, box"});
  slip.set_object("ball");
  for (double mu : {-0.1, 1.01, std::nan("")}) {
    slip.set_friction(mu);
    expect_error(c.inject(slip), v1::INVALID_ARGUMENT, "inject_fault.friction", {"0..1"});
  }
  EXPECT_TRUE(gw.backend().injected().empty()) << "a refused fault reached the backend";
}

TEST(InjectFault, AFaultTheBackendCannotMakeNamesTheBackendsThatCan) {
  FaultGateway gw(faults_config(true),
                  {FaultInjection::Kind::kLinkSilence, FaultInjection::Kind::kLinkNoise,
                   FaultInjection::Kind::kClear});
  Caller c(gw.port());
  v1::InjectFault stall = fault(v1::FAULT_KIND_SERVO_STALL);
  stall.set_channel("M2");
  expect_error(c.inject(stall), v1::FAULT_INJECTION_DISABLED, "",
               {"servo stall", "the twin backend", "link silence, link noise, clear"});
  // And what the backend itself refuses comes back with its reason.
  gw.backend().refuse_with("the emulator's control channel is closed");
  v1::InjectFault silence = fault(v1::FAULT_KIND_LINK_SILENCE);
  silence.set_duration_ms(100);
  expect_error(c.inject(silence), v1::FAULT_INJECTION_DISABLED, "",
               {"the emulator's control channel is closed"});
}

TEST(InjectFault, NeedsTheAdminRole) {
  Config config = faults_config(true);
  config.tokens = {AccessToken{"watcher", Role::kObserver, sha256_of("look")},
                   AccessToken{"alice", Role::kOperator, sha256_of("alice-secret")},
                   AccessToken{"root", Role::kAdmin, sha256_of("root-secret")}};
  FaultGateway gw(config, kEveryFault);
  v1::InjectFault stall = fault(v1::FAULT_KIND_SERVO_STALL);
  stall.set_channel("M2");
  for (const char* token : {"look", "alice-secret"}) {
    Caller c(gw.port(), token);
    ASSERT_TRUE(c.welcome().has_welcome()) << c.welcome().DebugString();
    EXPECT_EQ(c.welcome().welcome().capabilities().injectable_faults_size(), 5);
    expect_error(c.inject(stall), v1::PERMISSION_DENIED, "", {"inject_fault needs the admin role"});
  }
  EXPECT_TRUE(gw.backend().injected().empty());
  Caller root(gw.port(), "root-secret");
  EXPECT_TRUE(root.inject(stall).has_ack());
  EXPECT_EQ(gw.backend().injected().size(), 1u);
}

// --- The tracking check (Supervisor::check_tracking) ----------------------------------------

BackendState tracking_state(double time_s, double m3_measured, double m3_commanded) {
  BackendState s;
  s.time_s = time_s;
  s.commanded = {90, 90, m3_commanded, 90, 90, 73};
  s.measured = model::ServoDegrees{90, 90, m3_measured, 90, 90, 73};
  return s;
}

TEST(Supervisor, AJointOffItsCommandForLongFailsTheJobNamingIt) {
  const Supervisor sup(BackendCapabilities{.measured_joints = true});
  Supervisor::Watch watch;
  // Within the threshold for as long as it likes: nothing.
  for (int k = 0; k < 100; ++k)
    EXPECT_FALSE(sup.check_tracking(tracking_state(k * 0.02, 81.0, 90.0), watch));
  // Beyond it, but not yet for long enough; then back on: the clock starts again.
  double t = 2.0;
  for (int k = 0; k < 10; ++k, t += 0.02)
    EXPECT_FALSE(sup.check_tracking(tracking_state(t, 61.2, 90.0), watch));
  EXPECT_FALSE(sup.check_tracking(tracking_state(t, 89.0, 90.0), watch));
  t += 0.02;
  std::optional<JobFailure> failure;
  int frames = 0;
  for (; frames < 100 && !failure; ++frames, t += 0.02)
    failure = sup.check_tracking(tracking_state(t, 61.2, 90.0), watch);
  ASSERT_TRUE(failure);
  EXPECT_EQ(frames, 16);  // 0.30 s after the first frame off it
  EXPECT_EQ(failure->code, v1::BACKEND_FAULT);
  EXPECT_EQ(failure->message,
            "M3 is not following: measured 61.2 deg, commanded 90.0 deg for 0.30 s (a stalled or "
            "blocked servo)");
  // The gripper is never checked (it stops at what it closes on), nor a backend that cannot
  // measure its joints.
  Supervisor::Watch w2;
  BackendState gripper = tracking_state(0, 90, 90);
  (*gripper.measured)[5] = 20.0;
  for (int k = 0; k < 50; ++k) {
    gripper.time_s = k * 0.02;
    EXPECT_FALSE(sup.check_tracking(gripper, w2));
  }
  const Supervisor blind(BackendCapabilities{});
  Supervisor::Watch w3;
  for (int k = 0; k < 50; ++k)
    EXPECT_FALSE(blind.check_tracking(tracking_state(k * 0.02, 30.0, 90.0), w3));
}

}  // namespace
}  // namespace braccio::gateway
