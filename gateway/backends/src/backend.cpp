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

}  // namespace braccio::gateway
