// fuzz_session: bytes as they arrive on one client's TCP connection, through the wire-frame
// decoder and the request dispatcher, with the real planner, job engine, job store and hub
// behind it and the test FakeBackend playing the servo frames. Between requests the backend
// plays a few frames, so jobs start, run, finish, and are cancelled or e-stopped mid-motion.
//
// What must hold, whatever the bytes: the decoder yields the same frames however the stream is
// cut into reads; every request is answered once, naming its request_id; every error has a
// code and a message; job events come gapless and in order, and no job leaves a final state.
// A handler's exception is a finding too (the TCP session would end the session on it).

// <utility> first, in its own block so that clang-format keeps it there: Asio 1.74's
// awaitable.hpp uses std::exchange without including it.
#include <utility>

#include <spdlog/spdlog.h>

#include <boost/asio.hpp>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "braccio/api.hpp"
#include "braccio/api/job_states.hpp"
#include "braccio/api/wire_frame.hpp"
#include "braccio/common/build_paths.hpp"
#include "braccio/jobs/job_engine.hpp"
#include "braccio/jobs/job_store.hpp"
#include "braccio/model/servo_calibration.hpp"
#include "braccio/server/config.hpp"
#include "braccio/server/dispatcher.hpp"
#include "braccio/server/hub.hpp"
#include "braccio/server/server.hpp"
#include "braccio/server/telemetry.hpp"
#include "fake_backend.hpp"
#include "fuzz_check.hpp"

namespace braccio::gateway {
namespace {

using test_support::FakeBackend;

// Servo frames played after each request (0.5 s of motion), and at most at the end.
constexpr int kFramesPerRequest = 25;
constexpr int kMaxFramesAtEnd = 1500;
// The engine refuses a plan that takes longer than its max_planning_s (5 s); past twice that,
// the engine has lost track of one.
constexpr std::chrono::seconds kMaxPlanningWait{10};

const model::ArmModel& arm() {
  static const model::ArmModel m = model::ArmModel::load(braccio::build_paths::urdf());
  return m;
}

const Config& config() {
  static const Config c = [] {
    Config defaults;
    defaults.limits.max_frame_bytes = 1 << 16;  // smaller than a real gateway's, for speed
    return defaults;
  }();
  return c;
}

const Planner& planner() {
  static const Planner p(arm(), planner_options(config().limits, FakeBackend::kServoFrameS));
  return p;
}

v1::ServerMessage decode_one(const WireFrame& frame) {
  WireFrameDecoder decoder(frame->size());
  std::string_view data(*frame);
  FUZZ_CHECK(decoder.next(data) == WireFrameDecoder::Status::kFrame && data.empty(),
             "the gateway sent bytes that are not one wire frame");
  v1::ServerMessage m;
  FUZZ_CHECK(m.ParseFromString(decoder.body()),
             "the gateway sent a frame that is not a "
             "ServerMessage");
  return m;
}

void check_error(const v1::Error& e, const std::string& where) {
  FUZZ_CHECK(e.code() != v1::ERROR_CODE_UNSPECIFIED && !e.message().empty(),
             where + ": an error without a code or a message: '" + e.message() + "'");
}

// The client's side of the connection: everything the gateway sends it, decoded.
class RecordingPeer final : public Peer {
 public:
  explicit RecordingPeer(RequestHandler& handler) : handler_(handler) {}

  std::uint64_t id() const override { return 1; }
  const std::string& name() const override { return name_; }
  const std::string& address() const override { return address_; }
  bool welcomed() const override { return welcomed_; }
  void set_welcomed(const std::string& client_name) override {
    welcomed_ = true;
    name_ = client_name.empty() ? address_ : client_name;
  }
  bool closed() const override { return closed_; }
  void send(WireFrame frame) override {
    if (closed_ || saying_goodbye_) return;  // as the TCP session: nothing after a Goodbye
    received.push_back(decode_one(frame));
  }
  void push_telemetry(const WireFrame& frame) override { decode_one(frame); }
  void drop_telemetry() override {}
  void goodbye(const v1::Error& reason) override {
    if (closed_ || saying_goodbye_) return;
    check_error(reason, "goodbye");
    saying_goodbye_ = true;
  }
  void close() override {
    if (closed_) return;
    closed_ = true;
    handler_.closed(*this);
  }
  bool saying_goodbye() const { return saying_goodbye_; }

  std::vector<v1::ServerMessage> received;

 private:
  RequestHandler& handler_;
  std::string address_ = "127.0.0.1:40000";
  std::string name_ = address_;
  bool welcomed_ = false;
  bool closed_ = false;
  bool saying_goodbye_ = false;
};

// One gateway, assembled as the Server assembles it, around one peer.
class Gateway {
 public:
  Gateway()
      : backend_(BackendCapabilities{.measured_joints = true},
                 model::joints_to_servo(arm(), arm().home())),
        store_(config().limits.job_history),
        engine_(
            planner(), backend_, store_,
            JobEngine::Options{.max_queue_depth = config().limits.max_queue_depth},
            [this](const v1::Job& job, std::uint64_t owner) {
              // Posted, as the Server does: after the request that caused it is answered.
              boost::asio::post(io_, [this, job, owner] { hub_.broadcast_job(job, owner); });
            },
            [this](std::function<void()> f) { boost::asio::post(io_, std::move(f)); }),
        hub_(io_, [this](std::uint64_t seq) { return telemetry(seq); }),
        dispatcher_(io_, config(), engine_, poses_, hub_,
                    make_welcome(arm(), backend_, planner().limits(), config().limits), [] {}),
        peer_(std::make_shared<RecordingPeer>(dispatcher_)) {
    hub_.add(peer_);
  }
  Gateway(const Gateway&) = delete;
  Gateway& operator=(const Gateway&) = delete;
  ~Gateway() {
    // Let the rate ticks end before the hub they run in is gone.
    hub_.stop();
    work_.reset();
    io_.poll();
  }

  RecordingPeer& peer() { return *peer_; }

  void request(const v1::ClientMessage& m) {
    dispatcher_.handle(*peer_, m);
    play(kFramesPerRequest);
  }
  /// Plays servo frames until no job is left (at most `max_frames`), then shuts down.
  void finish() {
    for (int i = 0; i < kMaxFramesAtEnd && (engine_.running() || engine_.queued() > 0); ++i)
      play(1);
    engine_.shutdown("the fuzz input ended");
    io_.poll();
    peer_->close();
    io_.poll();
  }

 private:
  void play(int frames) {
    settle();
    for (int i = 0; i < frames; ++i) {
      engine_.on_state(backend_.step());
      settle();
    }
  }
  /// Runs what is ready, and waits for the plans being made (on the engine's worker thread) to
  /// come back, so that every input plays out the same way.
  void settle() {
    io_.poll();
    const auto deadline = std::chrono::steady_clock::now() + kMaxPlanningWait;
    while (engine_.planning()) {
      FUZZ_CHECK(std::chrono::steady_clock::now() < deadline,
                 "a plan did not come back within " +
                     std::to_string(std::chrono::duration<double>(kMaxPlanningWait).count()) +
                     " s");
      io_.run_one_for(std::chrono::milliseconds(10));
    }
    io_.poll();
  }
  WireFrame telemetry(std::uint64_t seq) {
    v1::ServerMessage m;
    fill_telemetry(backend_.latest(), *m.mutable_telemetry());
    m.mutable_telemetry()->set_seq(seq);
    return wire_frame_of(m);
  }

  boost::asio::io_context io_;
  // Keeps poll() and run_one_for() from stopping the io_context when it runs out of work.
  boost::asio::executor_work_guard<boost::asio::io_context::executor_type> work_ =
      boost::asio::make_work_guard(io_);
  FakeBackend backend_;
  InMemoryJobStore store_;
  JobEngine engine_;
  PoseBook poses_{store_};
  Hub hub_;
  Dispatcher dispatcher_;
  std::shared_ptr<RecordingPeer> peer_;
};

// What the decoder makes of a stream: the bodies of its whole frames, then how it ended.
struct Decoded {
  std::vector<std::string> bodies;
  WireFrameDecoder::Status end = WireFrameDecoder::Status::kNeedMore;
  bool mid_frame = false;
};

/// The stream fed in reads of `read_size(i)` bytes.
template <class ReadSize>
Decoded decode_stream(std::string_view stream, ReadSize read_size) {
  WireFrameDecoder decoder(config().limits.max_frame_bytes);
  Decoded out;
  for (std::size_t i = 0; !stream.empty(); ++i) {
    std::string_view read = stream.substr(0, read_size(i));
    stream.remove_prefix(read.size());
    while (!read.empty()) {
      const WireFrameDecoder::Status st = decoder.next(read);
      if (st == WireFrameDecoder::Status::kNeedMore) {
        FUZZ_CHECK(read.empty(), "the decoder wants more with bytes left in the read");
        break;
      }
      if (st != WireFrameDecoder::Status::kFrame) {
        out.end = st;
        return out;
      }
      FUZZ_CHECK(decoder.body().size() <= decoder.max_frame_bytes(),
                 "a frame of " + std::to_string(decoder.body().size()) + " bytes passed the limit");
      out.bodies.push_back(decoder.body());
    }
  }
  out.mid_frame = decoder.mid_frame();
  return out;
}

void check_answers(const std::vector<std::uint64_t>& request_ids,
                   const std::vector<v1::ServerMessage>& received) {
  std::map<std::uint64_t, int> unanswered;
  for (std::uint64_t id : request_ids) ++unanswered[id];
  std::map<std::uint64_t, v1::JobState> last_state;
  std::uint64_t last_event_seq = 0;
  for (const v1::ServerMessage& m : received) {
    switch (m.body_case()) {
      case v1::ServerMessage::kJobEvent: {
        const v1::JobEvent& e = m.job_event();
        FUZZ_CHECK(m.request_id() == 0,
                   "a job event names request " + std::to_string(m.request_id()));
        // The only peer owns every job, so it sees every event: the counter has no gaps.
        FUZZ_CHECK(e.seq() == last_event_seq + 1, "job event " + std::to_string(e.seq()) +
                                                      " after " + std::to_string(last_event_seq));
        last_event_seq = e.seq();
        const std::uint64_t job = e.job().job_id();
        auto it = last_state.find(job);
        if (it != last_state.end()) {
          FUZZ_CHECK(!is_final(it->second) || it->second == e.job().state(),
                     "job " + std::to_string(job) + " left its final state " +
                         v1::JobState_Name(it->second) + " for " +
                         v1::JobState_Name(e.job().state()));
        }
        last_state[job] = e.job().state();
        if (e.job().has_error() && e.job().error().code() != v1::ERROR_CODE_UNSPECIFIED)
          check_error(e.job().error(), "job " + std::to_string(job));
        break;
      }
      case v1::ServerMessage::kTelemetry:
      case v1::ServerMessage::kGoodbye:
        FUZZ_CHECK(false, "a telemetry beat or a goodbye among the responses");
        break;
      default: {
        auto it = unanswered.find(m.request_id());
        FUZZ_CHECK(it != unanswered.end() && it->second > 0,
                   "a response to request " + std::to_string(m.request_id()) +
                       ", which was not asked (or was answered already)");
        --it->second;
        if (m.has_error()) check_error(m.error(), "request " + std::to_string(m.request_id()));
        if (m.has_submit_job_reply() && m.submit_job_reply().state() == v1::JOB_STATE_REJECTED)
          check_error(m.submit_job_reply().error(), "submit " + std::to_string(m.request_id()));
        break;
      }
    }
  }
  for (const auto& [id, missing] : unanswered) {
    FUZZ_CHECK(missing == 0, "request " + std::to_string(id) + " was not answered");
  }
}

}  // namespace
}  // namespace braccio::gateway

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace braccio::gateway;
  static const bool quiet = [] {
    spdlog::set_level(spdlog::level::off);  // a log line per request would be all we measure
    return true;
  }();
  (void)quiet;
  const std::string_view stream(reinterpret_cast<const char*>(data), size);

  // However the stream is cut into reads, the decoder yields the same.
  const Decoded whole = decode_stream(stream, [&](std::size_t) { return stream.size(); });
  const Decoded cut = decode_stream(stream, [](std::size_t i) { return 1 + i % 7; });
  FUZZ_CHECK(whole.bodies == cut.bodies && whole.end == cut.end && whole.mid_frame == cut.mid_frame,
             "the stream decodes to " + std::to_string(whole.bodies.size()) + " frames at once, " +
                 std::to_string(cut.bodies.size()) + " in small reads");

  Gateway gateway;
  std::vector<std::uint64_t> request_ids;
  for (const std::string& body : whole.bodies) {
    if (gateway.peer().saying_goodbye()) break;  // the session reads nothing more
    braccio::v1::ClientMessage m;
    if (!m.ParseFromString(body)) continue;  // MALFORMED_FRAME, answered by the session
    request_ids.push_back(m.request_id());
    gateway.request(m);
  }
  gateway.finish();
  if (braccio::fuzz::tracing()) {
    for (const braccio::v1::ServerMessage& m : gateway.peer().received) {
      std::string line = "request " + std::to_string(m.request_id()) + ": ";
      if (m.has_job_event()) {
        line += "job " + std::to_string(m.job_event().job().job_id()) + " " +
                to_string(m.job_event().job().state()) + " " + m.job_event().job().phase();
      } else if (m.has_error()) {
        line += "error " + m.error().message();
      } else if (m.has_submit_job_reply()) {
        line += std::string("submit ") + to_string(m.submit_job_reply().state()) + " " +
                m.submit_job_reply().error().message();
      } else {
        line += m.GetDescriptor()->FindFieldByNumber(m.body_case())->name();
      }
      braccio::fuzz::trace(line);
    }
  }
  check_answers(request_ids, gateway.peer().received);
  return 0;
}
