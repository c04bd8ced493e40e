#include "braccio_fw/commands.h"

namespace braccio {
namespace fw {

int8_t message_arg_count(uint8_t id) {
  switch (id) {
#define BRACCIO_FW_CASE(id, name, args) \
  case id:                              \
    return name##_args::kCount;
    BRACCIO_FW_COMMANDS(BRACCIO_FW_CASE)
    BRACCIO_FW_RESPONSES(BRACCIO_FW_CASE)
#undef BRACCIO_FW_CASE
    default:
      return -1;
  }
}

DecodeResult decode_message(const uint8_t* payload, uint8_t length, uint8_t* pos, Message* out) {
  if (*pos >= length) return DecodeResult::kEnd;
  int32_t id = 0;
  uint8_t p = *pos;
  if (!vlq_decode(payload, length, &p, &id)) return DecodeResult::kTruncated;
  const int8_t argc = (id >= 0 && id <= 0xff) ? message_arg_count(static_cast<uint8_t>(id)) : -1;
  out->id = static_cast<uint8_t>(id);
  if (argc < 0) return DecodeResult::kUnknown;
  out->argc = static_cast<uint8_t>(argc);
  for (uint8_t i = 0; i < out->argc; ++i) {
    if (!vlq_decode(payload, length, &p, &out->args[i])) return DecodeResult::kTruncated;
  }
  *pos = p;
  return DecodeResult::kMessage;
}

void encode_message(BlockWriter& writer, uint8_t id, const int32_t* args, uint8_t argc) {
  writer.append(id);
  for (uint8_t i = 0; i < argc; ++i) writer.append(args[i]);
}

}  // namespace fw
}  // namespace braccio
