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

}  // namespace braccio::gateway
