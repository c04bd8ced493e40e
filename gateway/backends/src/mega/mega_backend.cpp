#include "braccio/backends/mega/mega_backend.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <boost/asio.hpp>
#include <chrono>
#include <climits>
#include <cmath>
#include <condition_variable>
#include <cstdio>

#include <termios.h>

#include "braccio/backends/mega/cell_twin.hpp"
#include "braccio/backends/mega/emulator_process.hpp"
#include "braccio/backends/mega/firmware_identity.hpp"
#include "braccio/backends/mega/harness_channel.hpp"
#include "braccio/backends/mega/shadow_twin.hpp"
#include "braccio/backends/twin/twin_backend.hpp"
#include "braccio/common/build_paths.hpp"
#include "braccio/model/forward_kinematics.hpp"
#include "braccio/model/servo_calibration.hpp"
#include "braccio/sim/scene.hpp"
#include "braccio_fw/host_link.h"
#include "serial_speed.hpp"

namespace braccio::gateway {
namespace {

namespace asio = boost::asio;

constexpr unsigned kBaud = 250000;    // firmware/PROTOCOL.md: exact at 16 MHz
constexpr double kTickS = 0.005;      // the state machine's period
constexpr double kBannerWaitS = 2.0;  // a Mega's bootloader, then the banner
constexpr double kIdentifyTimeoutS = 1.0;
constexpr double kLinkLostS = 0.5;       // no answer this long: the link is lost
constexpr double kRetryS = 1.0;          // between attempts to open the device
constexpr double kRefusedRetryS = 5.0;   // a mismatched firmware may be reflashed
constexpr double kStatusEveryS = 0.020;  // once a servo frame
constexpr double kCountersEveryS = 1.0;
constexpr int kMinStartLeadFrames = 4;         // a run's first setpoint at least 80 ms ahead
constexpr int kMaxStartLeadFrames = 20;        // and at most 400 ms, however bad the line
constexpr int kMinLeadFrames = 3;              // closer than this: restart at the start lead
constexpr int kMaxLeadFrames = 25;             // within the firmware's queue (32)
constexpr std::size_t kSetpointsPerBlock = 2;  // 2 x at most 24 bytes fit a 59-byte payload
constexpr auto kEmulatorStartTimeout = std::chrono::seconds(10);

std::size_t payload_bytes(const std::vector<std::vector<std::int32_t>>& messages) {
  std::size_t n = 0;
  std::uint8_t scratch[fw::kVlqMaxBytes];
  for (const auto& m : messages) {
    for (std::int32_t v : m) n += fw::vlq_encode(v, scratch);
  }
  return n;
}

const char* channel_name(int channel) {
  static const char* names[] = {"", "M1", "M2", "M3", "M4", "M5", "M6"};
  return channel >= 1 && channel <= 6 ? names[channel] : "";
}

std::string refusal_text(const fw::Message& m, std::uint64_t seq) {
  using A = fw::setpoint_refused_args;
  const int reason = m.args[A::reason];
  const int channel = m.args[A::channel];
  const double value = m.args[A::value];
  const double limit = m.args[A::limit];
  char text[200];
  switch (reason) {
    case fw::kRefusedJointLimit:
      std::snprintf(text, sizeof text, "%s %.2f deg is beyond its limit %.2f deg",
                    channel_name(channel), value / 100.0, limit / 100.0);
      break;
    case fw::kRefusedSpeedLimit:
      std::snprintf(text, sizeof text, "%s would step %.2f deg where %.2f deg is allowed",
                    channel_name(channel), value / 100.0, limit / 100.0);
      break;
    case fw::kRefusedFloorGuard:
      std::snprintf(text, sizeof text,
                    "the floor guard: the lowest point at %.1f mm is under %.1f mm", value / 10.0,
                    limit / 10.0);
      break;
    case fw::kRefusedLate:
      std::snprintf(text, sizeof text, "late: frame %.0f, the first allowed was %.0f", value,
                    limit);
      break;
    case fw::kRefusedOutOfOrder:
      std::snprintf(text, sizeof text, "out of order: frame %.0f, the first allowed was %.0f",
                    value, limit);
      break;
    case fw::kRefusedQueueFull:
      std::snprintf(text, sizeof text, "the firmware's queue is full (%.0f of %.0f)", value, limit);
      break;
    case fw::kRefusedHeld:
      std::snprintf(text, sizeof text, "the firmware holds the arm (flags %.0f)", value);
      break;
    default:
      std::snprintf(text, sizeof text, "reason %d", reason);
  }
  return "the firmware refused setpoint " + std::to_string(seq) + " (frame " +
         std::to_string(static_cast<std::uint32_t>(m.args[A::frame])) + "): " + text;
}

}  // namespace

// The io thread's state: everything below runs on io_ only.
class MegaBackend::Link {
 public:
  explicit Link(MegaBackend& owner)
      : owner_(owner), port_(io_), tick_(io_), epoch_(std::chrono::steady_clock::now()) {}

  void run() {
    asio::post(io_, [this] { on_tick(); });
    io_.run();
  }

  void request_stop() {
    asio::post(io_, [this] {
      stopping_ = true;
      log_link_health();
      if (phase_ == Phase::kRunning && host_) {
        // Hold where the arm is before the port closes (the watchdog would too, 500 ms later).
        boost::system::error_code ec;
        asio::write(port_, asio::buffer(host_->send({{fw::kMsg_flush_queue}}, now_s())), ec);
      }
      close_port();
      emulator_.reset();
      tick_.cancel();
      io_.stop();
    });
  }

  /// Blocks until the first connection is identified or has failed, or `timeout` passes.
  void wait_first_outcome(std::chrono::milliseconds timeout) {
    std::unique_lock lock(outcome_mutex_);
    outcome_cv_.wait_for(lock, timeout, [&] { return first_outcome_; });
  }

 private:
  enum class Phase { kClosed, kWaitBanner, kIdentifying, kRunning, kRefused };

  double now_s() const {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - epoch_).count();
  }

  void report_first_outcome() {
    {
      std::lock_guard lock(outcome_mutex_);
      first_outcome_ = true;
    }
    outcome_cv_.notify_all();
  }

  std::string device_name() const {
    return owner_.config_.emulator ? "the emulator's pty " + device_ : device_;
  }

  void log_link_health() const {
    const fw::HostLink::Health& h = host_ ? host_->health() : link_totals_now_;
    spdlog::info(
        "mega: link health: round trip {:.1f} ms, {} blocks sent, {} retransmitted, {} NAKs, {} "
        "bad blocks from the firmware, {} seen by it, {} links lost; while streaming the "
        "firmware held {}..{} setpoints ahead",
        h.last_rtt_s * 1e3, h.blocks_sent, h.retransmitted, h.naks, h.bad_blocks,
        firmware_bad_blocks_, reconnects_, depth_min_ == INT32_MAX ? 0 : depth_min_, depth_max_);
  }

  // ----- the state machine's clock

  void on_tick() {
    if (stopping_) return;
    const double now = now_s();
    switch (phase_) {
      case Phase::kClosed:
      case Phase::kRefused:
        if (now >= retry_at_) open_link(now);
        break;
      case Phase::kWaitBanner:
        if (now - opened_at_ >= kBannerWaitS) {
          spdlog::info("mega: no banner from {} within {:.0f} s; sending identify", device_name(),
                       kBannerWaitS);
          send_identify(now);
        }
        break;
      case Phase::kIdentifying:
        write(host_->poll(now));  // identify again after a NAK (also the one of a resync)
        if (now - identify_sent_at_ > kIdentifyTimeoutS) {
          lose(now, "no answer to identify within 1 s (is the Braccio firmware flashed?)");
        }
        break;
      case Phase::kRunning:
        if (now - last_rx_at_ > kLinkLostS) {
          lose(now, "no answer from the firmware for " +
                        std::to_string(static_cast<int>((now - last_rx_at_) * 1000)) + " ms");
          break;
        }
        serve(now);
        break;
    }
    // Unconnected, the states still come once a servo frame, so that telemetry says why.
    if (phase_ != Phase::kRunning && now - last_emit_s_ >= MegaBackend::kServoFrameS) {
      emit(now, owner_.last_commanded());
    }
    tick_.expires_after(std::chrono::duration_cast<asio::steady_timer::duration>(
        std::chrono::duration<double>(kTickS)));
    tick_.async_wait([this](const boost::system::error_code& ec) {
      if (!ec) on_tick();
    });
  }

  // ----- connecting

  void open_link(double now) {
    ++generation_;
    try {
      if (owner_.config_.emulator) {
        // A fresh emulator each time: it boots, as a Mega does when its port is opened.
        emulator_.reset();
        emulator_ =
            std::make_unique<EmulatorProcess>(*owner_.config_.emulator, kEmulatorStartTimeout);
        device_ = emulator_->pty();
        owner_.set_emulator_control(emulator_->control());
        // With a scene, the twin behind the firmware reports on the emulator's side channel.
        harness_.reset();
        if (!emulator_->channel().empty())
          harness_ = std::make_unique<HarnessChannel>(emulator_->channel());
      } else {
        device_ = owner_.config_.device;
      }
      port_.open(device_);
      using base = asio::serial_port_base;
      port_.set_option(base::character_size(8));
      port_.set_option(base::parity(base::parity::none));
      port_.set_option(base::stop_bits(base::stop_bits::one));
      port_.set_option(base::flow_control(base::flow_control::none));
      const std::string speed = set_serial_speed(port_.native_handle(), kBaud);
      if (!speed.empty()) throw std::runtime_error("cannot set 250000 baud: " + speed);
    } catch (const std::exception& e) {
      close_port();
      emulator_.reset();
      const std::string what = device_.empty() ? std::string(e.what())
                                               : "cannot open " + device_name() + ": " + e.what();
      if (what != fault_) spdlog::error("mega: {}; trying again every {:.0f} s", what, kRetryS);
      fault_ = what + "; trying again every 1 s";
      phase_ = Phase::kClosed;
      retry_at_ = now + kRetryS;
      emit(now, owner_.last_commanded());  // latest() says why once start() returns
      report_first_outcome();
      return;
    }
    spdlog::info("mega: {} open at {} baud 8N1; waiting for the banner", device_name(), kBaud);
    // A board that did not reset on open (or one an earlier gateway left) is mid-sequence: the
    // link learns the seq it expects from its first answer instead of assuming seq 0.
    fw::HostLink::Options link_options;
    link_options.learn_sequence = true;
    host_ = std::make_unique<fw::HostLink>(link_options);
    // What a board sent before this open was for an earlier host. A fresh emulator's pty held
    // only this boot's banner (sent before the open when it boots fast): flushed, the banner
    // wait would run its whole 2 s.
    if (!owner_.config_.emulator) tcflush(port_.native_handle(), TCIFLUSH);
    phase_ = Phase::kWaitBanner;
    opened_at_ = last_rx_at_ = now;
    fault_ = "connecting to " + device_name() + ": waiting for the firmware";
    clock_known_ = false;
    stamping_ = false;
    stamped_.clear();
    start_read();
  }

  void send_identify(double now) {
    phase_ = Phase::kIdentifying;
    identify_sent_at_ = now;
    write(host_->send({{fw::kMsg_identify}}, now));
  }

  void on_identity(const fw::Message& m, double now) {
    const FirmwareIdentity firmware = identity_from(m);
    const std::string mismatch = identity_mismatch(firmware, expected_identity());
    if (!mismatch.empty()) {
      spdlog::error("mega: {}", mismatch);
      close_port();
      emulator_.reset();
      fault_ = "refused the firmware on " + device_ + ": " + mismatch;
      phase_ = Phase::kRefused;
      retry_at_ = now + kRefusedRetryS;
      emit(now, owner_.last_commanded());  // a job is refused for this, not as "connecting"
      report_first_outcome();
      return;
    }
    spdlog::info("mega: firmware {} on {}", to_string(firmware), device_name());
    if (host_->health().resyncs > 0) {
      spdlog::info("mega: the firmware was not reset on open: it expected seq {}, now followed",
                   (host_->next_seq() + fw::kSeqMask) & fw::kSeqMask);
    }
    identity_ = firmware;
    phase_ = Phase::kRunning;
    fault_.clear();
    status_asked_s_ = counters_asked_s_ = -1e9;
    serve(now);
  }

  void lose(double now, const std::string& why) {
    ++reconnects_;
    fault_ = "the link to the Mega on " + device_name() + " is lost: " + why +
             "; the firmware holds the arm; reconnecting";
    spdlog::error("mega: {}", fault_);
    log_link_health();
    close_port();
    phase_ = Phase::kClosed;
    {
      std::lock_guard lock(owner_.mutex_);
      owner_.pending_.clear();
      owner_.in_firmware_ = 0;
    }
    stamped_.clear();
    stamping_ = false;
    emit(now, owner_.last_commanded());  // the job engine fails the job now, not after the below
    emulator_.reset();                   // may wait for a stuck emulator to be killed
    retry_at_ = now_s() + kRetryS / 2;
  }

  void close_port() {
    ++generation_;
    boost::system::error_code ec;
    if (port_.is_open()) port_.close(ec);
    write_queue_.clear();
    writing_ = false;
    host_.reset();
  }

  // ----- bytes in and out

  void start_read() {
    port_.async_read_some(
        asio::buffer(rx_),
        [this, gen = generation_](const boost::system::error_code& ec, std::size_t n) {
          if (gen != generation_ || stopping_) return;
          const double now = now_s();
          if (ec) {
            if (ec != asio::error::operation_aborted) lose(now, "reading: " + ec.message());
            return;
          }
          on_bytes(n, now);
          if (gen == generation_) start_read();
        });
  }

  void write(std::vector<std::uint8_t> bytes) {
    if (bytes.empty() || !port_.is_open()) return;
    write_queue_.push_back(std::move(bytes));
    if (!writing_) write_next();
  }

  void write_next() {
    writing_ = true;
    asio::async_write(port_, asio::buffer(write_queue_.front()),
                      [this, gen = generation_](const boost::system::error_code& ec, std::size_t) {
                        if (gen != generation_ || stopping_) return;
                        writing_ = false;
                        write_queue_.pop_front();
                        if (ec) {
                          if (ec != asio::error::operation_aborted)
                            lose(now_s(), "writing: " + ec.message());
                          return;
                        }
                        if (!write_queue_.empty()) write_next();
                      });
  }

  void on_bytes(std::size_t n, double now) {
    last_rx_at_ = now;
    std::vector<fw::Message> messages;
    host_->receive(rx_.data(), n, now, &messages);
    const std::uint64_t gen = generation_;
    for (const fw::Message& m : messages) {
      on_message(m, now);
      if (gen != generation_) return;  // the link was closed by that message
    }
  }

  void on_message(const fw::Message& m, double now) {
    switch (m.id) {
      case fw::kMsg_banner:
        if (phase_ == Phase::kWaitBanner) {
          spdlog::info("mega: banner from {}: {}", device_name(), to_string(identity_from(m)));
          send_identify(now);
        } else if (phase_ == Phase::kRunning) {
          lose(now, "the firmware restarted (it sent its boot banner)");
        }
        return;
      case fw::kMsg_identify_reply:
        if (phase_ == Phase::kIdentifying) on_identity(m, now);
        return;
      case fw::kMsg_status:
        if (phase_ == Phase::kRunning) on_status(m, now);
        return;
      case fw::kMsg_counters:
        using A = fw::counters_args;
        firmware_bad_blocks_ = static_cast<std::uint32_t>(m.args[A::bad_blocks]);
        firmware_refused_ = static_cast<std::uint32_t>(m.args[A::refused_setpoints]);
        firmware_late_ = static_cast<std::uint32_t>(m.args[A::late_frames]);
        return;
      case fw::kMsg_setpoint_refused: {
        const auto frame = static_cast<std::uint32_t>(m.args[fw::setpoint_refused_args::frame]);
        auto it = stamped_.find(frame);
        if (it == stamped_.end()) return;  // one dropped by a hold meanwhile
        // The first refused since the last state is the one the job fails on.
        const std::string refusal = refusal_text(m, it->second.seq);
        if (refusal_.empty()) refusal_ = refusal;
        spdlog::warn("mega: {}", refusal);
        stamped_.erase(it);
        return;
      }
      case fw::kMsg_hold_event:
        spdlog::warn(
            "mega: the firmware holds the arm ({}) at frame {}",
            m.args[fw::hold_event_args::reason] == fw::kHoldEstop ? "e-stop" : "its link watchdog",
            static_cast<std::uint32_t>(m.args[fw::hold_event_args::frame]));
        return;
      case fw::kMsg_command_error:
        spdlog::error("mega: the firmware reports command error {} for command {}",
                      m.args[fw::command_error_args::code],
                      m.args[fw::command_error_args::command_id]);
        return;
      default:
        return;
    }
  }

  // ----- running: status, streaming, states

  double estimated_frame(double now) const {
    return static_cast<double>(status_frame_) + (now - status_at_s_) / MegaBackend::kServoFrameS;
  }

  void serve(double now) {
    write(host_->poll(now));
    bool hold = false;
    std::vector<Setpoint> batch;
    std::vector<std::vector<std::int32_t>> messages;
    if (now - status_asked_s_ >= kStatusEveryS) {
      messages.push_back({fw::kMsg_get_status});
      status_asked_s_ = now;
    }
    if (now - counters_asked_s_ >= kCountersEveryS) {
      messages.push_back({fw::kMsg_get_counters});
      counters_asked_s_ = now;
    }
    {
      std::lock_guard lock(owner_.mutex_);
      hold = owner_.hold_requested_;
      owner_.hold_requested_ = false;
    }
    if (hold) {
      // The firmware's own hold: its queue emptied, the arm at the pose it has now.
      messages.insert(messages.begin(), {fw::kMsg_flush_queue});
      stamped_.clear();
      stamping_ = false;
    }
    if (!messages.empty()) write(host_->send(messages, now));
    if (!clock_known_) return;

    const double frame = estimated_frame(now);
    for (;;) {
      std::vector<std::vector<std::int32_t>> block;
      std::vector<std::pair<std::uint32_t, Setpoint>> stamps;
      {
        std::lock_guard lock(owner_.mutex_);
        while (!owner_.pending_.empty() && stamps.size() < kSetpointsPerBlock) {
          if (!stamping_ || static_cast<double>(next_stamp_) < frame + kMinLeadFrames) {
            next_stamp_ = static_cast<std::uint32_t>(std::floor(frame)) + start_lead_frames();
            stamping_ = true;
          }
          const std::uint32_t stamp = next_stamp_ + static_cast<std::uint32_t>(stamps.size());
          if (static_cast<double>(stamp) > frame + kMaxLeadFrames) break;
          const Setpoint& sp = owner_.pending_[stamps.size()];
          block.push_back(fw::queue_setpoint_message(stamp, sp.servo_deg));
          if (!host_->can_send(payload_bytes(block))) {
            block.pop_back();
            break;
          }
          stamps.emplace_back(stamp, sp);
          if (stamps.size() == owner_.pending_.size()) break;
        }
        if (stamps.empty()) return;
        owner_.pending_.erase(owner_.pending_.begin(),
                              owner_.pending_.begin() + static_cast<long>(stamps.size()));
        next_stamp_ += static_cast<std::uint32_t>(stamps.size());
        owner_.in_firmware_ = stamped_.size() + stamps.size();
      }
      for (auto& [stamp, sp] : stamps) stamped_.emplace(stamp, sp);
      write(host_->send(block, now));
    }
  }

  // How far ahead a run's first setpoint is stamped: it must reach the firmware before its
  // frame begins (a late one is refused), so its block's round trip, the frame clock's
  // uncertainty (a status is up to a frame old, and the frame under way is taken) and the
  // retransmissions the line needs: one round of NAK or timeout on a clean line, three on one
  // that loses blocks. Every lead frame is wall time added to each job's start;
  // the frames after the first are streamed on ahead, up to kMaxLeadFrames.
  int start_lead_frames() const {
    const fw::HostLink::Health& h = host_->health();
    // A line that loses blocks shows NAKs and bad blocks; resends after a timeout alone come
    // from a busy firmware (a setpoint's checks take ~6 ms), whose blocks did arrive.
    const bool lossy = (h.naks + h.bad_blocks) * 20 > h.blocks_sent;  // over 5 % of the blocks
    const double lead_s = 2.0 * h.last_rtt_s + 2.0 * MegaBackend::kServoFrameS +
                          (lossy ? 3.0 : 1.0) * fw::HostLink::Options{}.retransmit_s;
    const int frames = static_cast<int>(std::ceil(lead_s / MegaBackend::kServoFrameS));
    return std::clamp(frames, kMinStartLeadFrames, kMaxStartLeadFrames);
  }

  void on_status(const fw::Message& m, double now) {
    using A = fw::status_args;
    const auto frame = static_cast<std::uint32_t>(m.args[A::frame]);
    const auto last_played = static_cast<std::uint32_t>(m.args[A::last_played_frame]);
    const int flags = m.args[A::flags];
    const std::int32_t depth = m.args[A::queue_depth];
    setpoints_ahead_ = static_cast<std::uint32_t>(std::max(depth, 0));
    if (depth > 0) {  // how far ahead the stream is, in setpoints queued on the firmware
      depth_max_ = std::max(depth_max_, depth);
      depth_min_ = std::min(depth_min_, depth);
    }
    model::ServoDegrees pose{};
    for (int i = 0; i < model::kJointCount; ++i) pose[i] = m.args[A::m1_cdeg + i] / 100.0;
    // The frame began within the last 20 ms; the reply took about half a round trip.
    status_frame_ = frame;
    status_at_s_ = now - host_->health().last_rtt_s / 2;
    const bool first = !clock_known_;
    clock_known_ = true;

    // Setpoints whose frame has come: played (up to the last played frame), or dropped late.
    std::optional<Setpoint> played;
    while (!stamped_.empty() && stamped_.begin()->first <= frame) {
      const auto& [stamp, sp] = *stamped_.begin();
      if (stamp <= last_played) {
        played = sp;
        if (harness_) {
          recently_played_.push_back(sp);
          if (recently_played_.size() > 16) recently_played_.pop_front();
        }
      } else {
        refusal_ = "the firmware dropped setpoint " + std::to_string(sp.seq) + " (frame " +
                   std::to_string(stamp) + "): it was still queued when its frame passed";
      }
      stamped_.erase(stamped_.begin());
    }
    {
      std::lock_guard lock(owner_.mutex_);
      if (played) {
        executed_seq_ = played->seq;
        owner_.last_commanded_ = played->servo_deg;
      } else if (stamped_.empty() && owner_.pending_.empty()) {
        // Idle (after a hold, or a new connection): the firmware's pose is the command, to its
        // 0.01 degree; the host's own degrees are kept while they round to it.
        for (int i = 0; i < model::kJointCount; ++i) {
          if (std::abs(owner_.last_commanded_[i] - pose[i]) > 0.006) {
            owner_.last_commanded_ = pose;
            break;
          }
        }
      }
      owner_.in_firmware_ = stamped_.size();
    }
    if ((flags & (fw::kFlagEstop | fw::kFlagWatchdog)) != 0) {
      if (first && (flags & fw::kFlagEstop) == 0) {
        // A board that did not reset on open: its watchdog held the arm when the host before
        // went away. Nothing of this connection was lost: take the hold back, no fault.
        spdlog::info("mega: the firmware's watchdog has held the arm since the last host left");
      } else {
        // Not a hold this backend asked for: report it, then let the firmware take setpoints
        // again (from the pose it holds) once the job engine has ended the job.
        firmware_hold_ = std::string("the firmware held the arm: ") +
                         ((flags & fw::kFlagWatchdog) ? "its link watchdog tripped (no block for "
                                                        "500 ms)"
                                                      : "its e-stop is set");
        spdlog::warn("mega: {}; resetting the hold", firmware_hold_);
      }
      stamped_.clear();
      stamping_ = false;
      write(host_->send({{fw::kMsg_reset_hold}}, now));
    }
    if (first || frame != last_emitted_frame_) {
      last_emitted_frame_ = frame;
      emit(now, pose);
      firmware_hold_.clear();
    }
    // After the healthy state is posted: start() returns on this, the gateway listens, and a
    // client's first job must not overtake that state and be refused as "connecting".
    if (first) report_first_outcome();
  }

  void emit(double now, const model::ServoDegrees& commanded) {
    last_emit_s_ = now;
    BackendState s;
    s.time_s = now;
    s.servo_frame = ++frames_emitted_;
    s.commanded = commanded;
    s.executed_seq = executed_seq_;
    if (auto q = model::servo_to_joints(owner_.model_, commanded)) {
      // Computed from the command: the Braccio's servos report nothing.
      s.X_WG = model::gripper_centre_pose(owner_.model_, *q);
      s.gripper_opening_m = 2.0 * (*q)[model::kJointCount - 1];
    }
    const std::string fault = !fault_.empty() ? fault_ : firmware_hold_;
    s.healthy = fault.empty();
    s.fault = fault;
    s.refusal = std::move(refusal_);
    refusal_.clear();
    LinkHealth link;
    if (host_) {
      const fw::HostLink::Health& h = host_->health();
      link_totals_now_ = h;
    }
    link.round_trip_s = link_totals_now_.last_rtt_s;
    link.blocks_sent = link_totals_now_.blocks_sent;
    link.retransmitted = link_totals_now_.retransmitted;
    link.naks = link_totals_now_.naks;
    link.host_bad_blocks = link_totals_now_.bad_blocks;
    link.firmware_bad_blocks = firmware_bad_blocks_;
    link.reconnects = reconnects_;
    link.refused_setpoints = firmware_refused_;
    link.late_setpoints = firmware_late_;
    link.setpoints_ahead = phase_ == Phase::kRunning ? setpoints_ahead_ : 0;
    link.connected = phase_ == Phase::kRunning;
    s.link = link;
    if (harness_ && phase_ == Phase::kRunning) harness_->fill(owner_.model_, s, recently_played_);
    if (owner_.shadow_) {
      // What the firmware played this frame; off the link, nothing: the shadow holds.
      if (phase_ == Phase::kRunning) owner_.shadow_->follow(reconnects_, status_frame_, commanded);
      s.objects = owner_.shadow_->objects();
    }
    {
      std::lock_guard lock(owner_.mutex_);
      s.queued = owner_.pending_.size() + owner_.in_firmware_;
      owner_.latest_ = s;
    }
    if (owner_.on_state_) owner_.on_state_(s);
  }

  MegaBackend& owner_;
  asio::io_context io_{1};
  asio::serial_port port_;
  asio::steady_timer tick_;
  const std::chrono::steady_clock::time_point epoch_;
  std::unique_ptr<EmulatorProcess> emulator_;
  std::unique_ptr<HarnessChannel> harness_;  // the emulator's twin, when it has a scene
  std::unique_ptr<fw::HostLink> host_;
  std::array<std::uint8_t, 256> rx_{};
  std::deque<std::vector<std::uint8_t>> write_queue_;
  bool writing_ = false;
  std::uint64_t generation_ = 0;  // handlers of a closed connection find it changed
  bool stopping_ = false;

  Phase phase_ = Phase::kClosed;
  std::string device_;
  std::string fault_ = "not connected yet";
  std::string firmware_hold_;  // a hold the firmware took by itself, reported once
  FirmwareIdentity identity_;
  double retry_at_ = 0.0;
  double opened_at_ = 0.0;
  double identify_sent_at_ = 0.0;
  double last_rx_at_ = 0.0;
  double status_asked_s_ = -1e9;
  double counters_asked_s_ = -1e9;
  double last_emit_s_ = -1e9;

  // The firmware's clock: its frame at a status, and when (host seconds) that frame held.
  bool clock_known_ = false;
  std::uint32_t status_frame_ = 0;
  double status_at_s_ = 0.0;
  std::uint32_t last_emitted_frame_ = 0;
  // Streaming: the next frame to stamp, and what was stamped for which frame, not yet played.
  bool stamping_ = false;
  std::uint32_t next_stamp_ = 0;
  std::map<std::uint32_t, Setpoint> stamped_;
  std::uint64_t executed_seq_ = 0;
  std::deque<Setpoint> recently_played_;  // with a harness: to pair its frames with setpoints
  std::string refusal_;
  std::int64_t frames_emitted_ = 0;

  fw::HostLink::Health link_totals_now_;
  std::uint32_t firmware_bad_blocks_ = 0;  // the firmware's counters, since its boot
  std::uint32_t firmware_refused_ = 0;
  std::uint32_t firmware_late_ = 0;
  std::uint32_t setpoints_ahead_ = 0;  // its queue depth at the last status
  std::uint32_t reconnects_ = 0;
  std::int32_t depth_min_ = INT32_MAX;  // the firmware's queue depth seen while streaming
  std::int32_t depth_max_ = 0;

  std::mutex outcome_mutex_;
  std::condition_variable outcome_cv_;
  bool first_outcome_ = false;
};

MegaBackend::MegaBackend(const model::ArmModel& model, const MegaBackendConfig& config)
    : model_(model), config_(config) {
  // The firmware boots at home (servo 90 on M1..M5, the gripper closed).
  last_commanded_ = model::joints_to_servo(model_, model_.home());
  latest_.commanded = last_commanded_;
  latest_.healthy = false;
  latest_.fault = "not connected yet";
  if (has_twin()) scene_objects_ = scene_objects_of(sim::load_scene(config_.emulator->scene));
  if (config_.preflight) {
    cell_ = std::make_unique<const CellTwin>(
        model_,
        cell_scene_of(config_.cell_scene,
                      config_.emulator ? config_.emulator->scene : std::filesystem::path(),
                      braccio::build_paths::scene()),
        sim::load_scene(braccio::build_paths::scene()));
  }
  if (config_.shadow && !has_twin()) {
    shadow_ = std::make_unique<ShadowTwin>(
        model_, sim::load_scene(config_.cell_scene.empty() ? braccio::build_paths::scene()
                                                           : config_.cell_scene));
    scene_objects_ = scene_objects_of(shadow_->cell());
  }
}

MegaBackend::~MegaBackend() { stop(); }

void MegaBackend::set_emulator_control(std::string path) {
  std::lock_guard lock(mutex_);
  emulator_control_ = std::move(path);
}

std::vector<FaultInjection::Kind> MegaBackend::injectable_faults() const {
  if (!config_.emulator) return {};  // a board's link is real: never faults on demand
  if (has_twin()) {  // the twin behind the emulator stalls servos and lets objects slip
    return {FaultInjection::Kind::kLinkSilence, FaultInjection::Kind::kLinkNoise,
            FaultInjection::Kind::kServoStall, FaultInjection::Kind::kObjectSlip,
            FaultInjection::Kind::kClear};
  }
  return {FaultInjection::Kind::kLinkSilence, FaultInjection::Kind::kLinkNoise,
          FaultInjection::Kind::kClear};
}

std::optional<std::string> MegaBackend::inject_fault(const FaultInjection& fault) {
  if (!config_.emulator)
    return std::string("a board's link is real: faults on demand need backend.mega.emulator");
  HarnessControl control;
  control.kind = fault.kind;  // one enum: the control record carries it as it is
  switch (fault.kind) {
    case FaultInjection::Kind::kLinkSilence:
    case FaultInjection::Kind::kClear:
      break;
    case FaultInjection::Kind::kLinkNoise:
      control.corrupt_rate = fault.corrupt_rate;
      control.drop_rate = fault.drop_rate;
      break;
    case FaultInjection::Kind::kServoStall:
    case FaultInjection::Kind::kObjectSlip:
      if (!has_twin()) {
        return std::string("the emulator without a scene makes link faults only; a ") +
               to_string(fault.kind) +
               " needs the twin backend or the emulator's twin (backend.mega.emulator.scene)";
      }
      if (fault.kind == FaultInjection::Kind::kServoStall) {
        if (fault.servo_index < 0 || fault.servo_index >= model::kJointCount)
          return "servo index " + std::to_string(fault.servo_index) + " is not one: 0..5 (M1..M6)";
        control.servo_index = fault.servo_index;
      } else {
        const bool known =
            std::any_of(scene_objects_.begin(), scene_objects_.end(),
                        [&](const SceneObject& o) { return o.name == fault.object; });
        if (!known) return "no object named '" + fault.object + "' in the emulator's scene";
        if (!slip_friction_ok(fault.friction))
          return "friction " + std::to_string(fault.friction) + " is outside 0..1";
        control.object = fault.object;
        control.friction = fault.friction;
      }
      break;
  }
  control.duration_s = fault.duration_s;
  std::string path;
  {
    std::lock_guard lock(mutex_);
    path = emulator_control_;
  }
  return send_harness_control(path, control);
}

bool MegaBackend::has_twin() const { return config_.emulator && !config_.emulator->scene.empty(); }

BackendCapabilities MegaBackend::capabilities() const {
  // Only the emulator's twin measures: a board's servos report nothing.
  const bool twin = has_twin();
  return {.measured_joints = twin,
          .object_poses = twin,
          .grasp_state = twin,
          .gripper_pose = twin,
          .predicted_object_poses = shadow_ != nullptr,
          .predicted_grasp_state = shadow_ != nullptr,
          .preflight = cell_ != nullptr};
}

std::optional<std::vector<BackendState>> MegaBackend::dry_run(const DryRunRequest& request) const {
  if (!cell_) return std::nullopt;
  return cell_->dry_run(request);
}

std::vector<SceneObject> MegaBackend::scene_objects() const { return scene_objects_; }

std::vector<std::string> MegaBackend::object_names() const {
  std::vector<std::string> names;
  for (const SceneObject& o : scene_objects_) names.push_back(o.name);
  return names;
}

std::string MegaBackend::description() const {
  if (config_.emulator) {
    return "mega: the firmware in simavr (" + config_.emulator->program.filename().string() +
           "), 250000 baud" +
           (has_twin() ? ", the twin's physics behind it (scene " +
                             config_.emulator->scene.filename().string() + ")"
                       : std::string());
  }
  return "mega: " + config_.device + ", 250000 baud";
}

void MegaBackend::start(StateCallback on_state) {
  if (thread_.joinable()) return;
  on_state_ = std::move(on_state);
  link_ = std::make_unique<Link>(*this);
  thread_ = std::thread([this] { link_->run(); });
  // Longer than the emulator may take to print its pty, then the banner wait and identify: a
  // gateway that listened before would refuse the first jobs as "connecting" (seen under load).
  link_->wait_first_outcome(kEmulatorStartTimeout + std::chrono::seconds(10));
}

void MegaBackend::stop() {
  if (!thread_.joinable()) return;
  link_->request_stop();
  thread_.join();
  link_.reset();
}

void MegaBackend::push(const std::vector<Setpoint>& setpoints) {
  std::lock_guard lock(mutex_);
  pending_.insert(pending_.end(), setpoints.begin(), setpoints.end());
}

void MegaBackend::hold() {
  std::lock_guard lock(mutex_);
  pending_.clear();
  in_firmware_ = 0;
  hold_requested_ = true;
}

std::size_t MegaBackend::queued() const {
  std::lock_guard lock(mutex_);
  return pending_.size() + in_firmware_;
}

model::ServoDegrees MegaBackend::last_commanded() const {
  std::lock_guard lock(mutex_);
  return last_commanded_;
}

BackendState MegaBackend::latest() const {
  std::lock_guard lock(mutex_);
  return latest_;
}

}  // namespace braccio::gateway
