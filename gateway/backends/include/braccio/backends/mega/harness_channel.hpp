#pragma once
// The emulator's side channel: what the twin behind braccio-mega-sim measures, one record per
// servo frame, from the harness to the gateway over a Unix-domain SOCK_SEQPACKET socket (one
// record per packet). Never over the serial link: a real board shares that line and has no twin.
//
// The record is a fixed little-endian layout (firmware/sim/HARNESS_CHANNEL.md), written by the
// harness (encode_harness_record) and read here (decode_harness_record); both ends build from
// this file, so they cannot drift apart.
//
// The other way, host -> harness: control records (HarnessControl, faults on demand) on the
// emulator's control socket (--control PATH), which the harness opens with or without a scene.
//
// HarnessChannel is the gateway's reader: it connects to the socket the harness listens on,
// keeps the latest record (its own thread reads them), and fills the measured parts of a
// BackendState from it. Only the MegaBackend uses it, when its emulator runs with a scene.

#include <Eigen/Geometry>
#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <deque>
#include <filesystem>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "braccio/backends/backend.hpp"
#include "braccio/model/arm_model.hpp"

namespace braccio::gateway {

class HarnessChannelError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct HarnessObject {
  std::string name;                                        // the scene's, at most 63 bytes
  Eigen::Isometry3d X_WO = Eigen::Isometry3d::Identity();  // metres, world
  ObjectGrasp grasp = ObjectGrasp::kUnknown;
};

/// One servo frame of the twin behind the emulator.
struct HarnessRecord {
  static constexpr std::uint32_t kMagic = 0x31434842;  // "BHC1"
  static constexpr std::uint16_t kVersion = 1;
  static constexpr std::size_t kMaxObjects = 16;
  static constexpr std::size_t kMaxFaultBytes = 240;

  std::uint64_t avr_cycle = 0;  // the AVR's clock at the end of the frame (16 MHz)
  std::uint32_t frame = 0;      // the twin's servo frames since it started
  /// The share of the frame the servos were powered (pin 12 high): 1 powered, 0 limp.
  double servo_power = 0.0;
  bool pulsed = false;               // every servo pin has pulsed (else: no command yet)
  model::ServoDegrees pulsed_deg{};  // what the pins' pulse widths meant, M1..M6
  model::JointPositions measured = model::JointPositions::Zero();  // rad (m for the finger)
  double gripper_opening_m = 0.0;
  Eigen::Isometry3d X_WG = Eigen::Isometry3d::Identity();  // gripper centre
  bool twin_ok = true;
  std::string twin_fault;  // the twin's health fault, cut to kMaxFaultBytes
  std::vector<HarnessObject> objects;
};

/// The record's bytes (one packet). Names and the fault are cut to their maxima; throws
/// HarnessChannelError for more than kMaxObjects objects.
std::vector<std::uint8_t> encode_harness_record(const HarnessRecord& record);
/// The record in `bytes`, or why they are not one ("record of 12 bytes: expected at least 280").
std::optional<HarnessRecord> decode_harness_record(const std::uint8_t* bytes, std::size_t length,
                                                   std::string* why = nullptr);

/// A fault the gateway asks the emulator for (InjectFault), one per packet on its control
/// socket: link silence (nothing crosses the serial link for duration_s), link noise (the
/// corrupt and drop rates of --corrupt and --drop on every byte each way, for duration_s or
/// until cleared), a servo stall (the twin's servo servo_index stops where it is until cleared),
/// an object slip (the twin's object `object` takes friction `friction` until cleared), or clear
/// (every one undone: the link as it was started, the servos free, the scene's frictions). The
/// stall and the slip need the twin behind the emulator (--scene).
struct HarnessControl {
  static constexpr std::uint32_t kMagic = 0x314B4842;  // "BHK1"
  static constexpr std::uint16_t kVersion = 1;
  static constexpr double kMaxDurationS = 60.0;
  static constexpr double kMaxRate = 0.5;
  static constexpr int kServoCount = 6;  // M1..M6
  static constexpr std::size_t kMaxObjectNameBytes = 63;
  static constexpr double kMaxFriction = 1.0;
  enum class Kind : std::uint8_t {
    kLinkSilence = 1,
    kLinkNoise = 2,
    kClear = 3,
    kServoStall = 4,
    kObjectSlip = 5,
  };
  Kind kind = Kind::kClear;
  double duration_s = 0.0;    // silence: (0, 60]; noise: [0, 60], 0 = until cleared
  double corrupt_rate = 0.0;  // noise: 0..0.5 of the bytes each way
  double drop_rate = 0.0;     // noise: 0..0.5
  int servo_index = 0;        // servo stall: 0..5 (M1..M6)
  std::string object{};       // object slip: the scene's name, 1..63 bytes
  double friction = 0.0;      // object slip: the new friction coefficient, 0..1
};
const char* to_string(HarnessControl::Kind kind);  // "link silence", ..., "object slip"

/// The control record's bytes (one packet; HARNESS_CHANNEL.md): the link kinds and clear in 31
/// bytes, a stall in 8, a slip in 16 and its object's name. Throws HarnessChannelError for what
/// the layout cannot carry (a servo index outside 0..255, an object name past 63 bytes); other
/// out-of-range fields are written as they are, for the reader to refuse.
std::vector<std::uint8_t> encode_harness_control(const HarnessControl& control);
/// The control record in `bytes`, or why they are not one (length, magic, version, kind, a
/// duration, rate, servo index, friction or object name out of its range).
std::optional<HarnessControl> decode_harness_control(const std::uint8_t* bytes, std::size_t length,
                                                     std::string* why = nullptr);
/// Sends `control` to the harness listening at `socket_path`; the reason for a person if it
/// cannot (no harness there, the socket refused it), nothing once it is sent. Blocks at most
/// briefly (a local connect and one packet).
std::optional<std::string> send_harness_control(const std::filesystem::path& socket_path,
                                                const HarnessControl& control);

class HarnessChannel {
 public:
  /// Connects to the harness's socket; throws HarnessChannelError naming the path and why.
  explicit HarnessChannel(const std::filesystem::path& socket_path);
  ~HarnessChannel();
  HarnessChannel(const HarnessChannel&) = delete;
  HarnessChannel& operator=(const HarnessChannel&) = delete;

  /// The latest record, and how long ago (wall clock) it arrived; empty before the first.
  struct Latest {
    HarnessRecord record;
    std::chrono::steady_clock::duration age{};
  };
  std::optional<Latest> latest() const;
  std::uint64_t records_received() const { return received_; }
  std::uint64_t records_malformed() const { return malformed_; }

  /// A record older than this means the harness has stopped reporting.
  static constexpr std::chrono::milliseconds kStaleAfter{500};

  /// Fills `state` from the latest record: measured joints (servo degrees, through the model's
  /// calibration), the gripper's pose and opening, the objects and their grasp. A missing or
  /// stale record, a twin fault or servos without full power make the state unhealthy (unless it
  /// is already, with its own fault) saying which.
  ///
  /// The twin's latest frame is usually the one before the firmware's present frame (it is
  /// reported once the AVR has run through it), so the state is paired with the setpoint that
  /// frame played: the newest of `recently_played` whose pose the pulses meant (to 0.06 degree,
  /// their resolution) gives executed_seq and commanded. So the measured joints always belong to
  /// the setpoint reported, as on the twin backend, one frame later in wall time.
  void fill(const model::ArmModel& model, BackendState& state,
            const std::deque<Setpoint>& recently_played = {}) const;

 private:
  void read_loop();

  int fd_ = -1;
  std::filesystem::path path_;
  std::chrono::steady_clock::time_point opened_at_{};
  mutable std::mutex mutex_;
  std::optional<HarnessRecord> latest_;
  std::chrono::steady_clock::time_point latest_at_{};
  std::atomic<std::uint64_t> received_{0};
  std::atomic<std::uint64_t> malformed_{0};
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

}  // namespace braccio::gateway
