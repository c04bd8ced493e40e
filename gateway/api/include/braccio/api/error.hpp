#pragma once
// The API's Error (one ErrorCode, a message for a person, the field at fault).

#include <string>

#include "braccio/api.hpp"

namespace braccio::gateway {

inline v1::Error make_error(v1::ErrorCode code, std::string message, std::string field = {}) {
  v1::Error e;
  e.set_code(code);
  e.set_message(std::move(message));
  e.set_field(std::move(field));
  return e;
}

}  // namespace braccio::gateway
