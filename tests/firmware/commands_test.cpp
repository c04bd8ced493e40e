#include "braccio_fw/commands.h"

#include <gtest/gtest.h>

#include <string>

namespace braccio::fw {
namespace {

TEST(CommandTable, TextNamesEveryMessageWithItsArguments) {
  const std::string text = kCommandTableText;
  EXPECT_EQ(text.rfind("0 identify();1 get_status();", 0), 0u) << text;
  EXPECT_NE(text.find("3 queue_setpoint(frame m1_cdeg m2_cdeg m3_cdeg m4_cdeg m5_cdeg m6_cdeg);"),
            std::string::npos);
  EXPECT_NE(text.find("36 setpoint_refused(frame reason channel value limit);"), std::string::npos);
  // The hash is the table's FNV-1a, recomputed here the long way.
  uint32_t hash = 2166136261u;
  for (unsigned char c : text) hash = (hash ^ c) * 16777619u;
  EXPECT_EQ(hash, kCommandTableHash);
}

TEST(CommandTable, ArgCounts) {
  EXPECT_EQ(message_arg_count(kMsg_identify), 0);
  EXPECT_EQ(message_arg_count(kMsg_queue_setpoint), 7);
  EXPECT_EQ(message_arg_count(kMsg_status), 11);
  EXPECT_EQ(message_arg_count(7), -1);
  EXPECT_EQ(message_arg_count(255), -1);
}

TEST(Messages, EncodeDecodeSeveralInOneBlock) {
  BlockWriter writer;
  writer.begin();
  const int32_t setpoint[] = {123456, 9000, 1500, 18000, 0, 9000, 7300};
  encode_message(writer, kMsg_queue_setpoint, setpoint, 7);
  encode_message(writer, kMsg_get_status, nullptr, 0);
  ASSERT_FALSE(writer.overflow());
  const uint8_t* payload = writer.data() + kBlockHeader;
  const uint8_t length = writer.payload_length();
  uint8_t pos = 0;
  Message m;
  ASSERT_EQ(decode_message(payload, length, &pos, &m), DecodeResult::kMessage);
  EXPECT_EQ(m.id, kMsg_queue_setpoint);
  ASSERT_EQ(m.argc, 7);
  for (int i = 0; i < 7; ++i) EXPECT_EQ(m.args[i], setpoint[i]);
  ASSERT_EQ(decode_message(payload, length, &pos, &m), DecodeResult::kMessage);
  EXPECT_EQ(m.id, kMsg_get_status);
  EXPECT_EQ(decode_message(payload, length, &pos, &m), DecodeResult::kEnd);
}

TEST(Messages, UnknownAndTruncated) {
  const uint8_t unknown[] = {7};
  uint8_t pos = 0;
  Message m;
  EXPECT_EQ(decode_message(unknown, 1, &pos, &m), DecodeResult::kUnknown);
  EXPECT_EQ(m.id, 7);
  const uint8_t truncated[] = {kMsg_queue_setpoint, 1, 2, 3};
  pos = 0;
  EXPECT_EQ(decode_message(truncated, sizeof truncated, &pos, &m), DecodeResult::kTruncated);
  EXPECT_EQ(pos, 0) << "a truncated message consumes nothing";
}

}  // namespace
}  // namespace braccio::fw
