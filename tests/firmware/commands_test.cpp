#include "braccio_fw/commands.h"
#include "braccio/common/build_paths.hpp"

#include <gtest/gtest.h>

#include <fstream>
#include <map>
#include <regex>
#include <set>
#include <string>
#include <vector>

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
  EXPECT_EQ(message_arg_count(kMsg_status), 12);
  EXPECT_EQ(message_arg_count(kMsg_set_calibration), 6);
  EXPECT_EQ(message_arg_count(8), -1);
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
  const uint8_t unknown[] = {8};
  uint8_t pos = 0;
  Message m;
  EXPECT_EQ(decode_message(unknown, 1, &pos, &m), DecodeResult::kUnknown);
  EXPECT_EQ(m.id, 8);
  const uint8_t truncated[] = {kMsg_queue_setpoint, 1, 2, 3};
  pos = 0;
  EXPECT_EQ(decode_message(truncated, sizeof truncated, &pos, &m), DecodeResult::kTruncated);
  EXPECT_EQ(pos, 0) << "a truncated message consumes nothing";
}

// --- firmware/PROTOCOL.md's two tables against the X-macro tables ----------------------------

struct DocRow {
  std::string name;
  std::string text;  // the row after the name: arguments, reply
};

// Rows "| ID | `name` | ... |" of PROTOCOL.md (the reasons' table has no `name`, and is left).
std::map<int, DocRow> protocol_rows() {
  const std::filesystem::path document =
      braccio::build_paths::source_dir() / "firmware/PROTOCOL.md";
  std::ifstream in(document);
  EXPECT_TRUE(in) << document;
  const std::regex row(R"(^\| (\d+) \| `([a-z_]+)` \|(.*)$)");
  std::map<int, DocRow> rows;
  for (std::string line; std::getline(in, line);) {
    std::smatch m;
    if (std::regex_match(line, m, row)) rows[std::stoi(m[1])] = {m[2], m[3]};
  }
  return rows;
}

// The argument names a row gives: each `name`, and `m1_cdeg` .. `m6_cdeg` as the six.
std::set<std::string> documented_arguments(const std::string& text) {
  std::set<std::string> names;
  const std::regex quoted("`([a-z0-9_]+)`");
  for (std::sregex_iterator it(text.begin(), text.end(), quoted), end; it != end; ++it)
    names.insert((*it)[1]);
  const std::regex range(R"(`([a-z_]*)(\d+)([a-z_]*)` \.\. `\1(\d+)\3`)");
  for (std::sregex_iterator it(text.begin(), text.end(), range), end; it != end; ++it) {
    for (int i = std::stoi((*it)[2]); i <= std::stoi((*it)[4]); ++i)
      names.insert((*it)[1].str() + std::to_string(i) + (*it)[3].str());
  }
  return names;
}

struct TableEntry {
  int id;
  std::string name;
  std::string args;  // "(frame, reason)"
};

TEST(ProtocolDocument, ItsTablesAreTheCommandTables) {
  const std::vector<TableEntry> table = {
#define BRACCIO_FW_ENTRY(id, name, args) {id, #name, BRACCIO_FW_ARG_TEXT(args)},
      BRACCIO_FW_COMMANDS(BRACCIO_FW_ENTRY) BRACCIO_FW_RESPONSES(BRACCIO_FW_ENTRY)
#undef BRACCIO_FW_ENTRY
  };
  const std::map<int, DocRow> rows = protocol_rows();
  std::map<std::string, const DocRow*> by_name;
  for (const auto& [id, row] : rows) by_name[row.name] = &row;
  for (const TableEntry& e : table) {
    const auto it = rows.find(e.id);
    ASSERT_NE(it, rows.end()) << "PROTOCOL.md has no row for " << e.id << " " << e.name;
    EXPECT_EQ(it->second.name, e.name) << "PROTOCOL.md's row " << e.id;
    // "as `identify_reply`": the row takes another's arguments.
    std::set<std::string> documented = documented_arguments(it->second.text);
    std::smatch as;
    const std::string& text = it->second.text;
    if (std::regex_search(text, as, std::regex("as `([a-z_]+)`")) && by_name.count(as[1]))
      documented.merge(documented_arguments(by_name[as[1]]->text));
    const std::regex name("[a-z0-9_]+");
    for (std::sregex_iterator a(e.args.begin(), e.args.end(), name), end; a != end; ++a) {
      const std::string arg = a->str();
      EXPECT_TRUE(documented.count(arg))
          << "PROTOCOL.md's row " << e.id << " " << e.name << " does not name `" << arg << "`";
    }
  }
  for (const auto& [id, row] : rows) {
    bool in_table = false;
    for (const TableEntry& e : table) in_table = in_table || (e.id == id && e.name == row.name);
    EXPECT_TRUE(in_table) << "PROTOCOL.md documents " << id << " " << row.name
                          << ", which the command table does not have";
  }
}

}  // namespace
}  // namespace braccio::fw
