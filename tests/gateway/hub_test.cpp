// <utility> first, in its own block so that clang-format keeps it there: Asio 1.74's
// awaitable.hpp uses std::exchange without including it.
#include <utility>

#include "braccio/server/hub.hpp"

#include <gtest/gtest.h>

#include <array>
#include <chrono>
#include <functional>
#include <memory>
#include <new>
#include <string>
#include <string_view>
#include <vector>

#include "braccio/api/wire_frame.hpp"
#include "braccio/server/tcp_session.hpp"
#include "read_until_closed.hpp"

namespace braccio::gateway {
namespace {

namespace asio = boost::asio;
using asio::ip::tcp;
using namespace std::chrono_literals;

/// The one ServerMessage in a wire frame.
v1::ServerMessage decode(const WireFrame& frame) {
  WireFrameDecoder d(frame->size());
  std::string_view data(*frame);
  v1::ServerMessage m;
  EXPECT_EQ(d.next(data), WireFrameDecoder::Status::kFrame);
  EXPECT_TRUE(data.empty());
  EXPECT_TRUE(m.ParseFromString(d.body()));
  return m;
}

class FakePeer final : public Peer {
 public:
  explicit FakePeer(std::uint64_t id, bool welcomed = true)
      : id_(id), name_("peer " + std::to_string(id)), welcomed_(welcomed) {}

  std::uint64_t id() const override { return id_; }
  const std::string& name() const override { return name_; }
  const std::string& address() const override { return address_; }
  bool welcomed() const override { return welcomed_; }
  void set_welcomed(const std::string& client_name) override {
    welcomed_ = true;
    name_ = client_name;
  }
  bool closed() const override { return closed_; }
  void send(WireFrame frame) override { sent.push_back(std::move(frame)); }
  void push_telemetry(const WireFrame& frame) override { beats.push_back(frame); }
  void drop_telemetry() override { ++drops; }
  void goodbye(const v1::Error& reason) override { goodbyes.push_back(reason); }
  void close() override { closed_ = true; }

  void set_closed(bool closed) { closed_ = closed; }
  /// The Telemetry.seq of every beat received.
  std::vector<std::uint64_t> beat_seqs() const {
    std::vector<std::uint64_t> out;
    for (const WireFrame& f : beats) out.push_back(decode(f).telemetry().seq());
    return out;
  }

  std::vector<WireFrame> sent;
  std::vector<WireFrame> beats;
  std::vector<v1::Error> goodbyes;
  int drops = 0;

 private:
  std::uint64_t id_;
  std::string name_;
  std::string address_ = "127.0.0.1:1";
  bool welcomed_;
  bool closed_ = false;
};

void expect_consecutive_from_one(const std::vector<std::uint64_t>& seqs) {
  for (std::size_t i = 0; i < seqs.size(); ++i) {
    EXPECT_EQ(seqs[i], i + 1) << "beat " << i;
  }
}

/// Runs `io` until `done()` or the deadline; true if done.
template <class Done>
bool run_until(asio::io_context& io, Done done, std::chrono::milliseconds timeout = 3000ms) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (!done()) {
    if (std::chrono::steady_clock::now() >= deadline) return false;
    io.restart();
    io.run_for(5ms);
  }
  return true;
}

void run_for(asio::io_context& io, std::chrono::milliseconds d) {
  io.restart();
  io.run_for(d);
}

// A hub on a real io_context, its frame source counting its calls.
class HubTest : public ::testing::Test {
 protected:
  HubTest()
      : hub(io, [this](std::uint64_t seq) {
          ++source_calls;
          v1::ServerMessage m;
          m.mutable_telemetry()->set_seq(seq);
          return wire_frame_of(m);
        }) {}
  ~HubTest() override {
    // Every tick ends before the hub goes.
    hub.stop();
    run_until(io, [&] { return hub.active_rates().empty(); });
  }

  std::shared_ptr<FakePeer> add(std::uint64_t id, bool welcomed = true) {
    auto p = std::make_shared<FakePeer>(id, welcomed);
    hub.add(p);
    return p;
  }

  asio::io_context io;
  int source_calls = 0;
  Hub hub;
};

TEST_F(HubTest, EachRateHasOneTickSharedByItsPeers) {
  auto fast1 = add(1), fast2 = add(2), slow = add(3);
  hub.subscribe(1, 50);
  hub.subscribe(2, 50);
  hub.subscribe(3, 10);
  EXPECT_EQ(hub.active_rates(), (std::vector<std::uint32_t>{10, 50}));
  EXPECT_TRUE(hub.subscribed(1));
  run_for(io, 500ms);
  EXPECT_EQ(hub.active_rates(), (std::vector<std::uint32_t>{10, 50}));

  const std::size_t fast = fast1->beats.size(), slow_beats = slow->beats.size();
  EXPECT_GE(fast, 15u);
  EXPECT_LE(fast, 35u);
  EXPECT_GE(slow_beats, 3u);
  EXPECT_LE(slow_beats, 8u);
  // The peers at one rate get the very same frames: one frame source call per beat per rate.
  ASSERT_EQ(fast2->beats.size(), fast);
  for (std::size_t i = 0; i < fast; ++i) EXPECT_EQ(fast1->beats[i], fast2->beats[i]);
  EXPECT_EQ(static_cast<std::size_t>(source_calls), fast + slow_beats);
  // Each rate counts its own beats.
  expect_consecutive_from_one(fast1->beat_seqs());
  expect_consecutive_from_one(slow->beat_seqs());
}

TEST_F(HubTest, SubscribingAgainAtAnotherRateMovesThePeer) {
  auto p = add(1);
  hub.subscribe(1, 50);
  run_for(io, 200ms);
  const std::size_t at_50 = p->beats.size();
  EXPECT_GE(at_50, 5u);
  // The same rate again changes nothing: the beats go on with the next numbers.
  hub.subscribe(1, 50);
  run_for(io, 100ms);
  expect_consecutive_from_one(p->beat_seqs());
  const std::size_t before = p->beats.size();
  EXPECT_GT(before, at_50);

  hub.subscribe(1, 10);
  EXPECT_TRUE(hub.subscribed(1));
  // The 50 Hz tick, now empty, ends at its next beat.
  EXPECT_TRUE(run_until(io, [&] { return hub.active_rates() == std::vector<std::uint32_t>{10}; }))
      << hub.active_rates().size();
  const std::size_t moved = p->beats.size();
  run_for(io, 500ms);
  const std::size_t at_10 = p->beats.size() - moved;
  EXPECT_GE(at_10, 3u);
  EXPECT_LE(at_10, 8u);
  // The 10 Hz tick numbers its own beats from 1.
  const std::vector<std::uint64_t> seqs = p->beat_seqs();
  std::vector<std::uint64_t> tail(seqs.begin() + static_cast<std::ptrdiff_t>(before), seqs.end());
  expect_consecutive_from_one(tail);
  EXPECT_EQ(p->drops, 0);
}

TEST_F(HubTest, UnsubscribingStopsTheBeatsAndDropsTheUnwrittenOne) {
  auto a = add(1), b = add(2);
  hub.subscribe(1, 50);
  hub.subscribe(2, 50);
  run_for(io, 200ms);
  ASSERT_GT(a->beats.size(), 0u);
  hub.unsubscribe(1);
  EXPECT_FALSE(hub.subscribed(1));
  EXPECT_EQ(a->drops, 1);
  const std::size_t a_beats = a->beats.size(), b_beats = b->beats.size();
  run_for(io, 200ms);
  EXPECT_EQ(a->beats.size(), a_beats);
  EXPECT_GT(b->beats.size(), b_beats);  // the other peer goes on
  EXPECT_EQ(hub.active_rates(), (std::vector<std::uint32_t>{50}));

  hub.unsubscribe(2);
  EXPECT_TRUE(run_until(io, [&] { return hub.active_rates().empty(); }));
  const std::size_t b_final = b->beats.size();
  run_for(io, 100ms);
  EXPECT_EQ(b->beats.size(), b_final);
  EXPECT_EQ(hub.peer_count(), 2u);  // unsubscribed, still connected
}

TEST_F(HubTest, AClosedOrRemovedPeerGetsNoMoreBeats) {
  auto closing = add(1), leaving = add(2);
  hub.subscribe(1, 50);
  hub.subscribe(2, 50);
  run_for(io, 100ms);
  ASSERT_GT(closing->beats.size(), 0u);
  ASSERT_GT(leaving->beats.size(), 0u);
  closing->set_closed(true);
  hub.remove(2);
  EXPECT_EQ(hub.peer_count(), 1u);
  const std::size_t c = closing->beats.size(), l = leaving->beats.size();
  // Both leave at the next beat, and the empty tick ends.
  EXPECT_TRUE(run_until(io, [&] { return hub.active_rates().empty(); }));
  run_for(io, 100ms);
  EXPECT_EQ(closing->beats.size(), c);
  EXPECT_EQ(leaving->beats.size(), l);
  EXPECT_TRUE(hub.active_rates().empty());
}

TEST_F(HubTest, AJobEventReachesTheSubscribedWelcomedPeersAndTheOwner) {
  auto subscribed = add(1), owner = add(2), bystander = add(3), stranger = add(4, false);
  hub.subscribe(1, 10);
  hub.subscribe(4, 10);
  v1::Job job;
  job.set_job_id(42);
  job.set_state(v1::JOB_STATE_RUNNING);
  hub.broadcast_job(job, 2);
  job.set_state(v1::JOB_STATE_SUCCEEDED);
  hub.broadcast_job(job, 2);

  for (const auto& p : {subscribed, owner}) {
    ASSERT_EQ(p->sent.size(), 2u) << p->name();
    for (std::size_t i = 0; i < 2; ++i) {
      const v1::ServerMessage m = decode(p->sent[i]);
      ASSERT_TRUE(m.has_job_event());
      EXPECT_EQ(m.request_id(), 0u);
      EXPECT_EQ(m.job_event().job().job_id(), 42u);
      EXPECT_EQ(m.job_event().seq(), i + 1);  // gapless, per gateway
    }
    EXPECT_EQ(decode(p->sent[1]).job_event().job().state(), v1::JOB_STATE_SUCCEEDED);
  }
  EXPECT_EQ(subscribed->sent[0], owner->sent[0]);  // one encoding for every peer
  EXPECT_TRUE(bystander->sent.empty());
  EXPECT_TRUE(stranger->sent.empty());  // subscribed, but no Hello yet

  // A job of another owner reaches only the subscribed, welcomed peer.
  hub.broadcast_job(job, 99);
  EXPECT_EQ(subscribed->sent.size(), 3u);
  EXPECT_EQ(owner->sent.size(), 2u);
  EXPECT_TRUE(bystander->sent.empty());
}

// --- TcpSession on a real loopback connection ---------------------------------------------

class RecordingHandler final : public RequestHandler {
 public:
  void handle(Peer&, const v1::ClientMessage& message) override {
    requests.push_back(message);
    if (throw_on_request) throw std::bad_alloc();
  }
  bool throw_on_request = false;
  void closed(Peer& peer) override {
    ++closed_calls;
    closed_id = peer.id();
  }
  std::vector<v1::ClientMessage> requests;
  int closed_calls = 0;
  std::uint64_t closed_id = 0;
};

struct Connection {
  explicit Connection(asio::io_context& io, RecordingHandler& handler, TcpSession::Limits limits,
                      int client_receive_buffer = 0,
                      const std::shared_ptr<MemoryBudget>& budget = nullptr, std::uint64_t id = 17)
      : acceptor(io, tcp::endpoint(asio::ip::address_v4::loopback(), 0)), client(io) {
    client.open(tcp::v4());
    if (client_receive_buffer > 0)
      client.set_option(asio::socket_base::receive_buffer_size(client_receive_buffer));
    client.connect(acceptor.local_endpoint());
    session = std::make_shared<TcpSession>(acceptor.accept(), handler, id, limits, nullptr, budget);
    session->start();
  }
  tcp::acceptor acceptor;
  tcp::socket client;
  std::shared_ptr<TcpSession> session;
};

WireFrame pong(std::uint64_t request_id, std::size_t payload_bytes) {
  v1::ServerMessage m;
  m.set_request_id(request_id);
  m.mutable_pong()->set_payload(
      std::string(payload_bytes, static_cast<char>('a' + request_id % 26)));
  return wire_frame_of(m);
}

TEST(TcpSession, AClientThatNeverReadsIsDisconnected) {
  asio::io_context io;
  RecordingHandler handler;
  TcpSession::Limits limits;
  limits.max_frame_bytes = 1 << 20;
  limits.max_pending_events = 8;
  limits.slow_client_grace_s = 0.2;
  Connection c(io, handler, limits, 64 * 1024);
  const WireFrame big = pong(1, 1 << 20);
  // The first frames fill the socket's buffers and block the writer; the rest queue up.
  int sent = 0;
  for (; sent < 200 && !c.session->closed(); ++sent) {
    c.session->send(big);
    io.restart();
    io.poll();
  }
  EXPECT_TRUE(run_until(
      io, [&] { return c.session->closed(); }, 3000ms))
      << "still open after " << sent << " frames of 1 MB";
  EXPECT_TRUE(c.session->closed());
  EXPECT_GT(sent, 8) << "closed before its queue could fill";
  EXPECT_EQ(handler.closed_calls, 1);
  EXPECT_EQ(handler.closed_id, 17u);
  // Closed for good: what is sent now goes nowhere, and it is not closed twice.
  c.session->send(big);
  c.session->close();
  run_for(io, 20ms);
  EXPECT_EQ(handler.closed_calls, 1);
}

// A session whose own bounds (messages, bytes) are far past what the test sends: what ends it
// is something else.
TcpSession::Limits beyond_its_own_bounds() {
  TcpSession::Limits limits;
  limits.max_pending_events = 1000;
  limits.max_pending_bytes = 1u << 30;
  return limits;
}

// Under every count and byte bound, a client that reads nothing while output waits is closed
// once a write has waited unread_timeout_s, its memory with it.
TEST(TcpSession, AClientThatReadsNothingWhileOutputWaitsIsClosedAfterTheUnreadTimeout) {
  asio::io_context io;
  RecordingHandler handler;
  TcpSession::Limits limits = beyond_its_own_bounds();
  limits.unread_timeout_s = 0.5;
  Connection c(io, handler, limits, 64 * 1024);
  for (int i = 0; i < 8; ++i) c.session->send(pong(static_cast<std::uint64_t>(i), 1 << 20));
  const auto start = std::chrono::steady_clock::now();
  EXPECT_TRUE(run_until(
      io, [&] { return c.session->closed(); }, 3000ms));
  const auto took = std::chrono::steady_clock::now() - start;
  EXPECT_GE(took, 450ms);
  EXPECT_EQ(handler.closed_calls, 1);
}

// A gateway-wide budget sheds the session that holds the most; one that holds less stays.
TEST(TcpSession, TheMemoryBudgetShedsTheSessionHoldingTheMost) {
  asio::io_context io;
  RecordingHandler handler;
  TcpSession::Limits limits = beyond_its_own_bounds();
  limits.slow_client_grace_s = 0.2;
  const auto budget = MemoryBudget::make(6u << 20);
  Connection hoarder(io, handler, limits, 64 * 1024, budget, 1);
  Connection other(io, handler, limits, 64 * 1024, budget, 2);
  for (int i = 0; i < 2; ++i) other.session->send(pong(static_cast<std::uint64_t>(i), 1 << 20));
  for (int i = 0; i < 5; ++i) hoarder.session->send(pong(static_cast<std::uint64_t>(i), 1 << 20));
  EXPECT_TRUE(run_until(
      io, [&] { return hoarder.session->closed(); }, 3000ms))
      << "the session holding 5 MB was not shed";
  EXPECT_FALSE(other.session->closed()) << "the one holding 2 MB was shed too";
  EXPECT_EQ(budget->peers_shed(), 1u);
  EXPECT_LE(budget->total(), 6u << 20);
}

TEST(TcpSession, AClientThatReadsGetsEveryFrameInOrder) {
  asio::io_context io;
  RecordingHandler handler;
  TcpSession::Limits limits;
  limits.max_pending_events = 8;
  limits.slow_client_grace_s = 0.2;
  Connection c(io, handler, limits);

  constexpr std::uint64_t kFrames = 60;
  std::vector<std::uint64_t> got;
  std::string payload_seen;
  WireFrameDecoder decoder(1 << 20);
  std::array<char, 65536> buffer{};
  bool read_failed = false;
  std::function<void()> read_more = [&] {
    c.client.async_read_some(
        asio::buffer(buffer), [&](boost::system::error_code ec, std::size_t n) {
          if (ec) {
            read_failed = true;
            return;
          }
          std::string_view data(buffer.data(), n);
          while (!data.empty()) {
            if (decoder.next(data) != WireFrameDecoder::Status::kFrame) break;
            v1::ServerMessage m;
            ASSERT_TRUE(m.ParseFromString(decoder.body()));
            ASSERT_TRUE(m.has_pong());
            EXPECT_EQ(m.pong().payload().size(), 32u * 1024);
            EXPECT_EQ(m.pong().payload()[0], static_cast<char>('a' + m.request_id() % 26));
            got.push_back(m.request_id());
          }
          read_more();
        });
  };
  read_more();
  for (std::uint64_t i = 1; i <= kFrames; ++i) {
    c.session->send(pong(i, 32 * 1024));
    // The writer and the reader take turns, as on the server's io thread.
    io.restart();
    io.poll();
  }
  EXPECT_TRUE(run_until(
      io, [&] { return got.size() >= kFrames || read_failed; }, 2000ms))
      << got.size() << " of " << kFrames;
  ASSERT_EQ(got.size(), kFrames);
  for (std::uint64_t i = 0; i < kFrames; ++i) EXPECT_EQ(got[i], i + 1);
  EXPECT_FALSE(read_failed);
  EXPECT_FALSE(c.session->closed());
  EXPECT_EQ(handler.closed_calls, 0);

  // The client hangs up: the session closes and says so once.
  c.client.close();
  EXPECT_TRUE(run_until(
      io, [&] { return c.session->closed(); }, 2000ms));
  EXPECT_EQ(handler.closed_calls, 1);
}

// The bound is max_pending_events itself, not some multiple: the client is told SLOW_CONSUMER on
// the send after the writer's frame in flight, what the kernel's buffers took (at most its 4 MiB
// send buffer: four of these frames) and max_pending_events queued ones.
TEST(TcpSession, ASlowConsumerIsCutAtExactlyItsBound) {
  asio::io_context io;
  RecordingHandler handler;
  TcpSession::Limits limits;
  limits.max_pending_events = 8;
  limits.max_pending_bytes = std::size_t{1} << 32;  // the count is what trips here
  limits.slow_client_grace_s = 0.2;
  Connection c(io, handler, limits, 16 * 1024);
  const WireFrame big = pong(1, 1 << 20);  // far more than the socket buffers hold
  int sent = 0;
  for (; sent < 100 && !c.session->leaving(); ++sent) {
    c.session->send(big);
    io.restart();
    io.poll();
  }
  // 1 in flight + 0..4 in the kernel + 8 queued + the one that trips: 10..15 (twice the bound
  // would be 18 or more).
  EXPECT_GE(sent, 10);
  EXPECT_LE(sent, 15) << "the bound of 8 let " << sent << " through";
}

// A handler that throws (a bug, or std::bad_alloc) once vanished in the detached coroutine:
// no reply, no log, the socket left open. Now the client is answered INTERNAL and told
// goodbye, and that session alone ends.
TEST(TcpSession, AnExceptionInAHandlerIsAnsweredInternalAndEndsThatSession) {
  asio::io_context io;
  RecordingHandler handler;
  handler.throw_on_request = true;
  TcpSession::Limits limits;
  limits.slow_client_grace_s = 0.5;
  Connection c(io, handler, limits);
  v1::ClientMessage ping;
  ping.set_request_id(41);
  ping.mutable_ping()->set_payload("boom");
  asio::write(c.client, asio::buffer(encode_wire_frame(ping)));
  EXPECT_TRUE(run_until(
      io, [&] { return c.session->closed(); }, 2000ms));
  ASSERT_EQ(handler.requests.size(), 1u);
  EXPECT_EQ(handler.closed_calls, 1);

  // What the client got before the close: the request's Error, then the Goodbye.
  const std::vector<v1::ServerMessage> got = test_support::read_until_closed(c.client);
  ASSERT_EQ(got.size(), 2u);
  EXPECT_EQ(got[0].request_id(), 41u);
  ASSERT_TRUE(got[0].has_error());
  EXPECT_EQ(got[0].error().code(), v1::INTERNAL);
  EXPECT_NE(got[0].error().message().find("bad_alloc"), std::string::npos)
      << got[0].error().message();
  ASSERT_TRUE(got[1].has_goodbye());
  EXPECT_EQ(got[1].goodbye().reason().code(), v1::INTERNAL);
}

// The pending bound once counted messages only: a client that sent large Pings and never read
// held about 1 GB. It counts bytes too.
TEST(TcpSession, TheBacklogIsBoundedInBytesAsWellAsInMessages) {
  asio::io_context io;
  RecordingHandler handler;
  TcpSession::Limits limits;
  limits.max_pending_events = 100000;   // never the one that trips here
  limits.max_pending_bytes = 2u << 20;  // 2 MiB
  limits.slow_client_grace_s = 0.2;
  Connection c(io, handler, limits, 64 * 1024);
  const WireFrame frame = pong(1, 64 << 10);  // 64 KiB each
  int sent = 0;
  for (; sent < 1000 && !c.session->leaving(); ++sent) {
    c.session->send(frame);
    io.restart();
    io.poll();
  }
  EXPECT_TRUE(run_until(
      io, [&] { return c.session->closed(); }, 3000ms))
      << "still open after " << sent << " frames of 64 KiB";
  // 2 MiB of backlog plus what the socket and one 256 KiB write hold: far under 1000 frames.
  EXPECT_LT(sent, 200) << "the byte bound did not trip";
  EXPECT_GT(sent, 32) << "closed before 2 MiB were pending";
  EXPECT_EQ(handler.closed_calls, 1);
}

// A connection that never says Hello once stayed open for ever.
TEST(TcpSession, NoHelloInTimeClosesTheConnectionSayingWhy) {
  asio::io_context io;
  RecordingHandler handler;
  TcpSession::Limits limits;
  limits.hello_timeout_s = 0.2;
  limits.slow_client_grace_s = 0.2;
  Connection c(io, handler, limits);
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_TRUE(run_until(
      io, [&] { return c.session->closed(); }, 2000ms));
  EXPECT_GE(std::chrono::steady_clock::now() - t0, 190ms) << "closed before its timeout";
  const auto got = test_support::read_until_closed(c.client);
  ASSERT_EQ(got.size(), 1u);
  ASSERT_TRUE(got[0].has_goodbye());
  EXPECT_EQ(got[0].goodbye().reason().code(), v1::HELLO_REQUIRED);
  EXPECT_NE(got[0].goodbye().reason().message().find("limits.hello_timeout_s"), std::string::npos);
}

// A welcomed client that sends half a frame and stops once held its session (and the frame's
// buffer) for ever.
TEST(TcpSession, AFrameLeftHalfSentClosesTheConnectionSayingWhy) {
  asio::io_context io;
  RecordingHandler handler;
  TcpSession::Limits limits;
  limits.frame_timeout_s = 0.2;
  limits.slow_client_grace_s = 0.2;
  Connection c(io, handler, limits);
  c.session->set_welcomed("half");
  v1::ClientMessage ping;
  ping.set_request_id(5);
  ping.mutable_ping()->set_payload(std::string(1000, 'p'));
  const std::string whole = encode_wire_frame(ping);
  // A whole frame first: no timeout between frames, however long the client then waits.
  asio::write(c.client, asio::buffer(whole));
  run_for(io, 400ms);
  EXPECT_FALSE(c.session->closed()) << "an idle, welcomed client was closed";
  ASSERT_EQ(handler.requests.size(), 1u);
  asio::write(c.client, asio::buffer(whole.data(), whole.size() / 2));
  EXPECT_TRUE(run_until(
      io, [&] { return c.session->closed(); }, 2000ms));
  const auto got = test_support::read_until_closed(c.client);
  ASSERT_FALSE(got.empty());
  ASSERT_TRUE(got.back().has_goodbye());
  EXPECT_EQ(got.back().goodbye().reason().code(), v1::MALFORMED_FRAME);
  EXPECT_NE(got.back().goodbye().reason().message().find("half-sent"), std::string::npos);
  EXPECT_EQ(handler.requests.size(), 1u);
}

}  // namespace
}  // namespace braccio::gateway
