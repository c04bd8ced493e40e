#pragma once
// The cell's words that more than one room speaks, said once: an object's grasp state (the twin
// measures it, the backends report it, the emulator's side channel carries it, the API shows
// it), the faults made on demand (the API asks, the backends and the emulator make them), and
// the friction an object slip may set. Header-only and dependency-free, below the twin, the
// emulator (firmware/sim), the harness records and the gateway. The API's v1 enums stay the wire
// form, mapped to and from these once (gateway/jobs, gateway/server).

namespace braccio {

/// An object's grasp state, from its contacts and its motion relative to the hand. The values
/// are the harness record's grasp byte (firmware/sim/HARNESS_CHANNEL.md): never renumber.
enum class GraspState {
  kUnknown = 0,   // the reporter cannot tell (a backend that sees no objects); never the twin's
  kFree = 1,      // no contact with the arm (and not dropped)
  kTouched = 2,   // touched by the arm, but not held (one finger, or still resting on the table)
  kHeld = 3,      // pinched by both fingers, off the table, not moving relative to the hand
  kSlipping = 4,  // was held, and moves relative to the hand or has lost one finger
  kDropped = 5,   // was held, lost the fingers without the gripper opening; sticky until touched
};

constexpr const char* to_string(GraspState state) {
  switch (state) {
    case GraspState::kUnknown:
      return "unknown";
    case GraspState::kFree:
      return "free";
    case GraspState::kTouched:
      return "touched";
    case GraspState::kHeld:
      return "held";
    case GraspState::kSlipping:
      return "slipping";
    case GraspState::kDropped:
      return "dropped";
  }
  return "unknown";
}

/// A fault put in place on demand (InjectFault). The values are the harness control record's
/// kind byte (firmware/sim/HARNESS_CHANNEL.md): never renumber.
enum class FaultKind {
  kLinkSilence = 1,  // nothing crosses the serial link for a while (the Mega's emulator)
  kLinkNoise = 2,    // bytes corrupted and dropped each way (the Mega's emulator)
  kClear = 3,        // every fault undone
  kServoStall = 4,   // a twin's servo stops where it is
  kObjectSlip = 5,   // a twin's object takes another friction
};

constexpr const char* to_string(FaultKind kind) {
  switch (kind) {
    case FaultKind::kLinkSilence:
      return "link silence";
    case FaultKind::kLinkNoise:
      return "link noise";
    case FaultKind::kClear:
      return "clear";
    case FaultKind::kServoStall:
      return "servo stall";
    case FaultKind::kObjectSlip:
      return "object slip";
  }
  return "?";
}

/// The friction coefficient an object slip may set (the scenes' own are about 1): what the API,
/// the backends, the harness control record and the twin each check it against.
inline constexpr double kMinSlipFriction = 0.0;
inline constexpr double kMaxSlipFriction = 1.0;
/// Whether `friction` is in kMinSlipFriction..kMaxSlipFriction (false for NaN and infinities).
constexpr bool slip_friction_ok(double friction) {
  return friction >= kMinSlipFriction && friction <= kMaxSlipFriction;
}

}  // namespace braccio
