// MegaLink once connected: the firmware's messages, the stream and the states (mega_link.hpp).
#include <spdlog/spdlog.h>

#include <cmath>

#include "braccio/backends/mega/harness_channel.hpp"
#include "braccio/backends/mega/shadow_twin.hpp"
#include "braccio/model/forward_kinematics.hpp"
#include "braccio/model/servo_calibration.hpp"
#include "mega_link.hpp"

namespace braccio::gateway {
namespace {

constexpr double kStatusEveryS = 0.020;  // once a servo frame
constexpr double kCountersEveryS = 1.0;

}  // namespace

// ----- messages in

void MegaLink::on_bytes(const std::uint8_t* data, std::size_t n, double now) {
  last_rx_at_ = now;
  std::vector<fw::Message> messages;
  host_->receive(data, n, now, &messages);
  const std::uint64_t connection = connection_;
  for (const fw::Message& m : messages) {
    on_message(m, now);
    if (connection != connection_) return;  // the link was closed by that message
  }
}

void MegaLink::on_message(const fw::Message& m, double now) {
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
    case fw::kMsg_calibration_set:
      if (phase_ == Phase::kCalibrating) {
        on_calibration_set(
            static_cast<std::uint32_t>(m.args[fw::calibration_set_args::calibration_hash]), now);
      }
      return;
    case fw::kMsg_status:
      if (phase_ == Phase::kRunning) on_status(m, now);
      return;
    case fw::kMsg_counters:
      totals_.on_counters(m);
      return;
    case fw::kMsg_setpoint_refused: {
      const auto seq = streamer_.on_refused(
          static_cast<std::uint32_t>(m.args[fw::setpoint_refused_args::frame]));
      if (!seq) return;  // one dropped by a hold meanwhile
      // The first refused since the last state is the one the job fails on.
      const std::string refusal = refusal_text(m, *seq);
      if (refusal_.empty()) refusal_ = refusal;
      spdlog::warn("mega: {}", refusal);
      return;
    }
    case fw::kMsg_hold_event:
      spdlog::warn(
          "mega: the firmware holds the arm ({}) at frame {}",
          m.args[fw::hold_event_args::reason] == fw::kHoldEstop ? "e-stop" : "its link watchdog",
          static_cast<std::uint32_t>(m.args[fw::hold_event_args::frame]));
      return;
    case fw::kMsg_command_error:
      if (phase_ == Phase::kCalibrating &&
          m.args[fw::command_error_args::command_id] == fw::kMsg_set_calibration) {
        const int code = m.args[fw::command_error_args::code];
        refuse(now, std::string("the firmware refused the arm's calibration: ") +
                        (code == fw::kErrorOutOfRange
                             ? "an offset is past its max_servo_offset_deg (a firmware built "
                               "from another braccio.urdf?)"
                         : code == fw::kErrorQueueNotEmpty ? "setpoints were still queued"
                                                           : "error " + std::to_string(code)));
        return;
      }
      spdlog::error("mega: the firmware reports command error {} for command {}",
                    m.args[fw::command_error_args::code],
                    m.args[fw::command_error_args::command_id]);
      return;
    default:
      return;
  }
}

// ----- running: status, streaming, states

void MegaLink::serve(double now) {
  transport_.write(host_->poll(now));
  std::vector<std::vector<std::int32_t>> messages;
  if (now - status_asked_s_ >= kStatusEveryS) {
    messages.push_back({fw::kMsg_get_status});
    status_asked_s_ = now;
  }
  if (now - counters_asked_s_ >= kCountersEveryS) {
    messages.push_back({fw::kMsg_get_counters});
    counters_asked_s_ = now;
  }
  bool hold = false;
  {
    std::lock_guard lock(shared_.mutex);
    hold = shared_.hold_requested;
    shared_.hold_requested = false;
  }
  if (hold) {
    // The firmware's own hold: its queue emptied, the arm at the pose it has now.
    messages.insert(messages.begin(), {fw::kMsg_flush_queue});
    streamer_.restart();
  }
  if (!messages.empty()) transport_.write(host_->send(messages, now));
  if (!clock_known_) return;

  // Where the firmware's frame clock is now: the last status's frame, and the time since.
  const double frame =
      static_cast<double>(status_frame_) + (now - status_at_s_) / SetpointStreamer::kFrameS;
  for (;;) {
    std::vector<std::vector<std::int32_t>> block;
    {
      std::lock_guard lock(shared_.mutex);
      block = streamer_.next_block(shared_.pending, frame, *host_);
      if (block.empty()) return;
      shared_.in_firmware = streamer_.in_firmware();
    }
    transport_.write(host_->send(block, now));
  }
}

void MegaLink::on_status(const fw::Message& m, double now) {
  using A = fw::status_args;
  const auto frame = static_cast<std::uint32_t>(m.args[A::frame]);
  const auto last_played = static_cast<std::uint32_t>(m.args[A::last_played_frame]);
  const int flags = m.args[A::flags];
  if (const auto hash = static_cast<std::uint32_t>(m.args[A::calibration_hash]);
      hash != calibration_hash_) {
    lose(now, fmt::format("the firmware's calibration hash is {:08x}, not the arm's {:08x} (it "
                          "restarted, or another host calibrated it); reconnecting to give it "
                          "the arm's again",
                          hash, calibration_hash_));
    return;
  }
  totals_.on_queue_depth(m.args[A::queue_depth]);
  model::ServoDegrees pose{};
  for (int i = 0; i < model::kJointCount; ++i) pose[i] = m.args[A::m1_cdeg + i] / 100.0;
  // The frame began within the last 20 ms; the reply took about half a round trip.
  status_frame_ = frame;
  status_at_s_ = now - host_->health().last_rtt_s / 2;
  const bool first = !clock_known_;
  clock_known_ = true;

  SetpointStreamer::Progress progress = streamer_.on_status(frame, last_played);
  if (harness_) {
    for (const Setpoint& sp : progress.played) {
      recently_played_.push_back(sp);
      if (recently_played_.size() > 16) recently_played_.pop_front();
    }
  }
  if (!progress.dropped.empty()) refusal_ = std::move(progress.dropped);
  {
    std::lock_guard lock(shared_.mutex);
    if (!progress.played.empty()) {
      executed_seq_ = progress.played.back().seq;
      shared_.last_commanded = progress.played.back().servo_deg;
    } else if (streamer_.in_firmware() == 0 && shared_.pending.empty()) {
      // Idle (after a hold, or a new connection): the firmware's pose is the command, to its
      // 0.01 degree; the host's own degrees are kept while they round to it.
      for (int i = 0; i < model::kJointCount; ++i) {
        if (std::abs(shared_.last_commanded[i] - pose[i]) > 0.006) {
          shared_.last_commanded = pose;
          break;
        }
      }
    }
    shared_.in_firmware = streamer_.in_firmware();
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
    streamer_.restart();
    transport_.write(host_->send({{fw::kMsg_reset_hold}}, now));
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

void MegaLink::emit(double now, const model::ServoDegrees& commanded) {
  last_emit_s_ = now;
  BackendState s;
  s.time_s = now;
  s.servo_frame = ++frames_emitted_;
  s.commanded = commanded;
  s.executed_seq = executed_seq_;
  if (auto q = model::servo_to_joints(model_, commanded)) {
    // Computed from the command: the Braccio's servos report nothing.
    s.X_WG = model::gripper_centre_pose(model_, *q);
    s.gripper_opening_m = 2.0 * (*q)[model::kJointCount - 1];
  }
  const std::string fault = !fault_.empty() ? fault_ : firmware_hold_;
  s.healthy = fault.empty();
  s.fault = fault;
  s.refusal = std::move(refusal_);
  refusal_.clear();
  const bool connected = phase_ == Phase::kRunning;
  s.link = totals_.health(host_.get(), connected);
  if (harness_ && connected) harness_->fill(model_, s, recently_played_);
  if (shadow_) {
    // What the firmware played this frame; off the link, nothing: the shadow holds.
    if (connected) shadow_->follow(totals_.reconnects(), status_frame_, commanded);
    s.objects = shadow_->objects();
  }
  {
    std::lock_guard lock(shared_.mutex);
    s.queued = shared_.pending.size() + shared_.in_firmware;
    shared_.latest = s;
  }
  if (on_state_) on_state_(s);
}

}  // namespace braccio::gateway
