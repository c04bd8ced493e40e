#include "braccio/backends/backend.hpp"

namespace braccio::gateway {

const char* to_string(BackendKind kind) {
  switch (kind) {
    case BackendKind::kTwin:
      return "twin";
    case BackendKind::kMega:
      return "mega";
  }
  return "?";
}

const char* to_string(ObjectGrasp grasp) {
  switch (grasp) {
    case ObjectGrasp::kUnknown:
      return "unknown";
    case ObjectGrasp::kFree:
      return "free";
    case ObjectGrasp::kTouched:
      return "touched";
    case ObjectGrasp::kHeld:
      return "held";
    case ObjectGrasp::kSlipping:
      return "slipping";
    case ObjectGrasp::kDropped:
      return "dropped";
  }
  return "unknown";
}

const char* to_string(FaultInjection::Kind kind) {
  switch (kind) {
    case FaultInjection::Kind::kLinkSilence:
      return "link silence";
    case FaultInjection::Kind::kLinkNoise:
      return "link noise";
    case FaultInjection::Kind::kServoStall:
      return "servo stall";
    case FaultInjection::Kind::kObjectSlip:
      return "object slip";
    case FaultInjection::Kind::kClear:
      return "clear";
  }
  return "?";
}

}  // namespace braccio::gateway
