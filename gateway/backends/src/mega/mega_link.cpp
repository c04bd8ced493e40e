#include "mega_link.hpp"

#include <spdlog/spdlog.h>

#include <boost/asio/post.hpp>
#include <cmath>
#include <optional>

#include "braccio/backends/mega/emulator_process.hpp"
#include "braccio/backends/mega/harness_channel.hpp"
#include "braccio_fw/calibration.h"

namespace braccio::gateway {
namespace {

namespace asio = boost::asio;

constexpr double kTickS = 0.005;      // the state machine's period
constexpr double kBannerWaitS = 2.0;  // a Mega's bootloader, then the banner
constexpr double kIdentifyTimeoutS = 1.0;
constexpr double kLinkLostS = 0.5;      // no answer this long: the link is lost
constexpr double kRetryS = 1.0;         // between attempts to start the emulator
constexpr double kRefusedRetryS = 5.0;  // a mismatched firmware may be reflashed

}  // namespace

MegaLink::MegaLink(const model::ArmModel& model, const MegaBackendConfig& config,
                   ShadowTwin* shadow, LinkShared& shared, Backend::StateCallback on_state)
    : model_(model),
      config_(config),
      shadow_(shadow),
      shared_(shared),
      on_state_(std::move(on_state)),
      transport_(
          io_,
          [this](const std::uint8_t* data, std::size_t n) {
            if (!stopping_) on_bytes(data, n, now_s());
          },
          [this](const std::string& what) {
            if (!stopping_) lose(now_s(), what);
          }),
      tick_(io_),
      epoch_(std::chrono::steady_clock::now()) {
  std::array<std::int16_t, model::kJointCount> offsets{};
  for (int i = 0; i < model::kJointCount; ++i) {
    // ArmModel keeps its offsets to the centidegree, so this is exact.
    offsets_cdeg_[i] = static_cast<std::int32_t>(std::lround(model.servo_offsets_deg()[i] * 100.0));
    offsets[i] = static_cast<std::int16_t>(offsets_cdeg_[i]);
  }
  calibration_hash_ = fw::offsets_hash(offsets.data());
}

MegaLink::~MegaLink() = default;

void MegaLink::run() {
  asio::post(io_, [this] { on_tick(); });
  io_.run();
}

void MegaLink::request_stop() {
  asio::post(io_, [this] {
    stopping_ = true;
    totals_.log(host_.get());
    if (phase_ == Phase::kRunning && host_) {
      // Hold where the arm is before the port closes (the watchdog would too, 500 ms later).
      transport_.write_now(host_->send({{fw::kMsg_flush_queue}}, now_s()));
    }
    close_port();
    emulator_.reset();
    tick_.cancel();
    io_.stop();
  });
}

void MegaLink::wait_first_outcome(std::chrono::milliseconds timeout) {
  std::unique_lock lock(outcome_mutex_);
  outcome_cv_.wait_for(lock, timeout, [&] { return first_outcome_; });
}

double MegaLink::now_s() const {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - epoch_).count();
}

std::string MegaLink::device_name() const {
  return config_.emulator ? "the emulator's pty " + device_ : device_;
}

void MegaLink::report_first_outcome() {
  {
    std::lock_guard lock(outcome_mutex_);
    first_outcome_ = true;
  }
  outcome_cv_.notify_all();
}

model::ServoDegrees MegaLink::last_commanded() const {
  std::lock_guard lock(shared_.mutex);
  return shared_.last_commanded;
}

// ----- the state machine's clock

void MegaLink::on_tick() {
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
      transport_.write(host_->poll(now));  // identify again after a NAK (also a resync's)
      if (now - identify_sent_at_ > kIdentifyTimeoutS) {
        lose(now, "no answer to identify within 1 s (is the Braccio firmware flashed?)");
      }
      break;
    case Phase::kCalibrating:
      transport_.write(host_->poll(now));
      if (now - calibration_sent_at_ > kIdentifyTimeoutS)
        lose(now, "no answer to set_calibration within 1 s");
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
  if (phase_ != Phase::kRunning && now - last_emit_s_ >= SetpointStreamer::kFrameS)
    emit(now, last_commanded());
  tick_.expires_after(std::chrono::duration_cast<asio::steady_timer::duration>(
      std::chrono::duration<double>(kTickS)));
  tick_.async_wait([this](const boost::system::error_code& ec) {
    if (!ec) on_tick();
  });
}

// ----- connecting

void MegaLink::open_link(double now) {
  ++connection_;
  try {
    if (config_.emulator) {
      // A fresh emulator each time: it boots, as a Mega does when its port is opened.
      emulator_.reset();
      emulator_ = std::make_unique<EmulatorProcess>(*config_.emulator, kEmulatorStartTimeout);
      device_ = emulator_->pty();
      {
        std::lock_guard lock(shared_.mutex);
        shared_.emulator_control = emulator_->control();
      }
      // With a scene, the twin behind the firmware reports on the emulator's side channel.
      harness_.reset();
      if (!emulator_->channel().empty())
        harness_ = std::make_unique<HarnessChannel>(emulator_->channel());
    } else {
      device_ = config_.device;
    }
    // What a board sent before this open was for an earlier host. A fresh emulator's pty held
    // only this boot's banner (sent before the open when it boots fast): flushed, the banner
    // wait would run its whole 2 s.
    transport_.open(device_, /*discard_earlier_input=*/!config_.emulator);
  } catch (const std::exception& e) {
    close_port();
    emulator_.reset();
    open_failed(now, e);
    return;
  }
  if (const std::optional<OpenRetryPacer::Recovery> recovery = open_pacer_.opened(now)) {
    // At warn, as the failures were: a config at log level warn sees them end.
    spdlog::warn("mega: {} opened after {} failed attempts over {:.0f} s (the last: {})",
                 device_name(), recovery->attempts, recovery->failing_for_s, recovery->last_reason);
  }
  spdlog::info("mega: {} open at {} baud 8N1; waiting for the banner", device_name(),
               SerialTransport::kBaud);
  // A board that did not reset on open (or one an earlier gateway left) is mid-sequence: the
  // link learns the seq it expects from its first answer instead of assuming seq 0.
  fw::HostLink::Options link_options;
  link_options.learn_sequence = true;
  host_ = std::make_unique<fw::HostLink>(link_options);
  phase_ = Phase::kWaitBanner;
  opened_at_ = last_rx_at_ = now;
  fault_ = "connecting to " + device_name() + ": waiting for the firmware";
  clock_known_ = false;
  streamer_.restart();
}

void MegaLink::open_failed(double now, const std::exception& e) {
  OpenDiagnosis diagnosis;
  if (config_.emulator) {  // the emulator's own errors say what they are
    diagnosis.reason =
        device_.empty() ? std::string(e.what()) : "cannot open " + device_name() + ": " + e.what();
    diagnosis.explanation = diagnosis.reason;
  } else {
    const auto* open_error = dynamic_cast<const DeviceOpenError*>(&e);
    diagnosis = diagnose_open_failure(device_, open_error ? open_error->error : 0, e.what(),
                                      "backend.mega.device", system_device_facts());
  }
  const OpenRetryPacer::Step step = open_pacer_.failed(diagnosis.reason, now);
  const double retry_in_s = config_.emulator ? kRetryS : step.retry_in_s;
  if (step.log == OpenRetryPacer::Log::kFull) {
    using P = OpenRetryPacer;
    const std::string pace =
        config_.emulator
            ? fmt::format("Trying again every {:.0f} s.", kRetryS)
            : fmt::format(
                  "Trying again in {:.0f} s, then after {:.0f} and {:.0f} s and every {:.0f} s; "
                  "a short line every {:.0f} s while the reason stays.",
                  P::kDelaysS[0], P::kDelaysS[1], P::kDelaysS[2], P::kDelaysS[3], P::kStillEveryS);
    spdlog::error("mega: {}\n  {}", diagnosis.explanation, pace);
  } else if (step.log == OpenRetryPacer::Log::kStill) {
    spdlog::warn("mega: still {}: {} attempts over {:.0f} s; trying again every {:.0f} s",
                 diagnosis.reason, step.attempts, step.failing_for_s, retry_in_s);
  }
  fault_ = diagnosis.reason + "; trying again in " + std::to_string(std::lround(retry_in_s)) + " s";
  phase_ = Phase::kClosed;
  retry_at_ = now + retry_in_s;
  emit(now, last_commanded());  // latest() says why once start() returns
  report_first_outcome();
}

void MegaLink::send_identify(double now) {
  phase_ = Phase::kIdentifying;
  identify_sent_at_ = now;
  transport_.write(host_->send({{fw::kMsg_identify}}, now));
}

void MegaLink::on_identity(const fw::Message& m, double now) {
  const FirmwareIdentity firmware = identity_from(m);
  const std::string mismatch = identity_mismatch(firmware, expected_identity());
  if (!mismatch.empty()) {
    refuse(now, mismatch);
    return;
  }
  spdlog::info("mega: firmware {} on {}", to_string(firmware), device_name());
  if (host_->health().resyncs > 0) {
    spdlog::info("mega: the firmware was not reset on open: it expected seq {}, now followed",
                 (host_->next_seq() + fw::kSeqMask) & fw::kSeqMask);
  }
  identity_ = firmware;
  // The arm's calibration, after emptying a queue an earlier host may have left (its setpoints
  // were judged by that host's calibration, and the firmware takes one only with none queued).
  std::vector<std::int32_t> calibration{fw::kMsg_set_calibration};
  calibration.insert(calibration.end(), offsets_cdeg_.begin(), offsets_cdeg_.end());
  phase_ = Phase::kCalibrating;
  calibration_sent_at_ = now;
  transport_.write(host_->send({{fw::kMsg_flush_queue}, calibration}, now));
}

void MegaLink::on_calibration_set(std::uint32_t firmware_hash, double now) {
  if (firmware_hash != calibration_hash_) {
    refuse(now, fmt::format("the firmware took the calibration with hash {:08x}, not the arm's "
                            "{:08x}: it computes the hash otherwise than this gateway",
                            firmware_hash, calibration_hash_));
    return;
  }
  spdlog::info("mega: the firmware judges with the arm's calibration (hash {:08x})",
               calibration_hash_);
  phase_ = Phase::kRunning;
  fault_.clear();
  status_asked_s_ = counters_asked_s_ = -1e9;
  serve(now);
}

void MegaLink::refuse(double now, const std::string& why) {
  spdlog::error("mega: {}", why);
  close_port();
  emulator_.reset();
  fault_ = "refused the firmware on " + device_ + ": " + why;
  phase_ = Phase::kRefused;
  retry_at_ = now + kRefusedRetryS;
  emit(now, last_commanded());  // a job is refused for this, not as "connecting"
  report_first_outcome();
}

void MegaLink::lose(double now, const std::string& why) {
  totals_.on_link_lost();
  fault_ = "the link to the Mega on " + device_name() + " is lost: " + why +
           "; the firmware holds the arm; reconnecting";
  spdlog::error("mega: {}", fault_);
  totals_.log(host_.get());
  close_port();
  phase_ = Phase::kClosed;
  {
    std::lock_guard lock(shared_.mutex);
    shared_.pending.clear();
    shared_.in_firmware = 0;
  }
  streamer_.restart();
  emit(now, last_commanded());  // the job engine fails the job now, not after the below
  emulator_.reset();            // may wait for a stuck emulator to be killed
  retry_at_ = now_s() + kRetryS / 2;
}

void MegaLink::close_port() {
  ++connection_;
  transport_.close();
  host_.reset();
}

}  // namespace braccio::gateway
