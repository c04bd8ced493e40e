#pragma once
// The harness room: the records of the emulator's side channel (firmware/sim/HARNESS_CHANNEL.md)
// and their codec, a leaf both ends build from, so they cannot drift apart: the harness behind
// braccio-mega-sim writes the twin's records and reads the control records, the gateway's Mega
// backend (backends/mega/harness_channel.hpp) the other way round.
//
// Owns: HarnessRecord (what the twin behind the emulator measures, one per servo frame, harness
// -> gateway), HarnessControl (a fault on demand, gateway -> harness), their bytes. May call: the
// arm model's types (braccio::model) and the cell's words (braccio/common/cell_types.hpp).
// Nothing of the backends: the emulator links this without the gateway.
//
// The records are a fixed little-endian layout (record_layout.hpp: its tables, which the
// document's are checked against), one per SOCK_SEQPACKET packet; never on the
// serial link: a real board shares that line and has no twin.

#include <Eigen/Geometry>
#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "braccio/common/cell_types.hpp"
#include "braccio/model/arm_model.hpp"

namespace braccio::gateway {

class HarnessChannelError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct HarnessObject {
  std::string name;                                        // the scene's, at most 63 bytes
  Eigen::Isometry3d X_WO = Eigen::Isometry3d::Identity();  // metres, world
  GraspState grasp = GraspState::kUnknown;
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
  using Kind = FaultKind;  // its values are the record's kind byte
  Kind kind = Kind::kClear;
  double duration_s = 0.0;    // silence: (0, 60]; noise: [0, 60], 0 = until cleared
  double corrupt_rate = 0.0;  // noise: 0..0.5 of the bytes each way
  double drop_rate = 0.0;     // noise: 0..0.5
  int servo_index = 0;        // servo stall: 0..5 (M1..M6)
  std::string object{};       // object slip: the scene's name, 1..63 bytes
  double friction = 0.0;      // object slip: the new friction coefficient, slip_friction_ok()
};

/// The control record's bytes (one packet; HARNESS_CHANNEL.md): the link kinds and clear in 31
/// bytes, a stall in 8, a slip in 16 and its object's name. Throws HarnessChannelError for what
/// the layout cannot carry (a servo index outside 0..255, an object name past 63 bytes); other
/// out-of-range fields are written as they are, for the reader to refuse.
std::vector<std::uint8_t> encode_harness_control(const HarnessControl& control);
/// The control record in `bytes`, or why they are not one (length, magic, version, kind, a
/// duration, rate, servo index, friction or object name out of its range).
std::optional<HarnessControl> decode_harness_control(const std::uint8_t* bytes, std::size_t length,
                                                     std::string* why = nullptr);

}  // namespace braccio::gateway
