// The side channel's layout tables (record_layout.hpp) against firmware/sim/HARNESS_CHANNEL.md
// and against the bytes the codec writes.
#include "braccio/harness/record_layout.hpp"

#include <gtest/gtest.h>

#include <cstring>
#include <fstream>
#include <regex>
#include <span>
#include <string>
#include <vector>

#include "braccio/common/build_paths.hpp"
#include "braccio/harness/records.hpp"

namespace braccio::gateway {
namespace {

using harness_layout::Field;
using harness_layout::fixed_bytes;

struct DocRow {
  std::string bytes, type, field;
};

// Every table under a "| bytes | type | field |" header, in the document's order.
std::vector<std::vector<DocRow>> document_tables() {
  const std::filesystem::path document =
      braccio::build_paths::source_dir() / "firmware/sim/HARNESS_CHANNEL.md";
  std::ifstream in(document);
  EXPECT_TRUE(in) << document;
  const std::regex row(R"(^\| ([^|]*?) \| ([^|]*?) \| (.*) \|$)");
  std::vector<std::vector<DocRow>> tables;
  bool in_table = false;
  for (std::string line; std::getline(in, line);) {
    std::smatch m;
    if (line == "| bytes | type | field |") {
      tables.emplace_back();
      in_table = true;
    } else if (in_table && line.rfind("|---", 0) == 0) {
      continue;
    } else if (in_table && std::regex_match(line, m, row)) {
      tables.back().push_back({m[1], m[2], m[3]});
    } else {
      in_table = false;
    }
  }
  return tables;
}

// A row as the document writes it: "48 | 6 x f64", "n | bytes".
DocRow as_written(const Field& f) {
  const std::string type(f.type);
  if (f.bytes == 0) return {"n", type, std::string(f.field)};
  return {std::to_string(f.bytes * f.count),
          f.count > 1 ? std::to_string(f.count) + " x " + type : type, std::string(f.field)};
}

void expect_same(std::span<const Field> code, const std::vector<DocRow>& doc, const char* what) {
  ASSERT_EQ(doc.size(), code.size()) << what << ": HARNESS_CHANNEL.md has " << doc.size()
                                     << " rows, record_layout.hpp " << code.size();
  for (std::size_t i = 0; i < code.size(); ++i) {
    const DocRow want = as_written(code[i]);
    EXPECT_EQ(doc[i].bytes, want.bytes) << what << " row " << i << " (" << want.field << ")";
    EXPECT_EQ(doc[i].type, want.type) << what << " row " << i << " (" << want.field << ")";
    EXPECT_EQ(doc[i].field.rfind(want.field, 0), 0u)
        << what << " row " << i << ": the document says \"" << doc[i].field
        << "\", the code's table \"" << want.field << "\"";
  }
}

TEST(HarnessChannelDocument, ItsTablesAreTheLayoutTables) {
  const auto tables = document_tables();
  ASSERT_EQ(tables.size(), 6u) << "the record, per object, the control header, kinds 1-3, 4, 5";
  expect_same(harness_layout::kRecordFields, tables[0], "record");
  expect_same(harness_layout::kObjectFields, tables[1], "per object");
  expect_same(harness_layout::kControlHeaderFields, tables[2], "control header");
  expect_same(harness_layout::kLinkControlFields, tables[3], "kinds 1, 2 and 3");
  expect_same(harness_layout::kStallControlFields, tables[4], "kind 4");
  expect_same(harness_layout::kSlipControlFields, tables[5], "kind 5");
}

// Where a field starts in a record, from the table.
std::size_t offset_of(std::span<const Field> fields, std::string_view name) {
  std::size_t offset = 0;
  for (const Field& f : fields) {
    if (f.field == name) return offset;
    offset += f.bytes * f.count;
  }
  ADD_FAILURE() << "no field " << name;
  return 0;
}

template <typename T>
T read_at(const std::vector<std::uint8_t>& bytes, std::size_t offset) {
  T value{};
  EXPECT_LE(offset + sizeof value, bytes.size());
  if (offset + sizeof value <= bytes.size())
    std::memcpy(&value, bytes.data() + offset, sizeof value);
  return value;
}

TEST(HarnessChannelDocument, TheCodecWritesTheTablesLayout) {
  HarnessRecord r;
  r.avr_cycle = 123456789012ull;
  r.frame = 4242;
  r.servo_power = 0.25;
  r.gripper_opening_m = 0.031;
  r.twin_fault = "xy";
  r.objects.push_back({"ball", Eigen::Isometry3d::Identity(), GraspState::kHeld});
  const std::vector<std::uint8_t> bytes = encode_harness_record(r);
  const auto& fields = harness_layout::kRecordFields;
  EXPECT_EQ(bytes.size(), fixed_bytes(fields) + 2 + fixed_bytes(harness_layout::kObjectFields) + 4);
  EXPECT_EQ(read_at<std::uint32_t>(bytes, offset_of(fields, "magic")), HarnessRecord::kMagic);
  EXPECT_EQ(read_at<std::uint16_t>(bytes, offset_of(fields, "object count")), 1);
  EXPECT_EQ(read_at<std::uint64_t>(bytes, offset_of(fields, "AVR cycle")), r.avr_cycle);
  EXPECT_EQ(read_at<std::uint32_t>(bytes, offset_of(fields, "the twin's frame number")), r.frame);
  EXPECT_EQ(read_at<double>(bytes, offset_of(fields, "servo power")), r.servo_power);
  EXPECT_EQ(read_at<double>(bytes, offset_of(fields, "the gripper's opening")),
            r.gripper_opening_m);
  EXPECT_EQ(read_at<std::uint16_t>(bytes, offset_of(fields, "length of the twin's fault text")), 2);

  HarnessControl link;
  link.kind = HarnessControl::Kind::kLinkNoise;
  EXPECT_EQ(encode_harness_control(link).size(),
            fixed_bytes(harness_layout::kControlHeaderFields) +
                fixed_bytes(harness_layout::kLinkControlFields));
  HarnessControl stall;
  stall.kind = HarnessControl::Kind::kServoStall;
  EXPECT_EQ(encode_harness_control(stall).size(),
            fixed_bytes(harness_layout::kControlHeaderFields) +
                fixed_bytes(harness_layout::kStallControlFields));
  HarnessControl slip;
  slip.kind = HarnessControl::Kind::kObjectSlip;
  slip.object = "box";
  EXPECT_EQ(encode_harness_control(slip).size(),
            fixed_bytes(harness_layout::kControlHeaderFields) +
                fixed_bytes(harness_layout::kSlipControlFields) + 3);
}

}  // namespace
}  // namespace braccio::gateway
