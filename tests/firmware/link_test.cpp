#include "braccio_fw/link.h"

#include <gtest/gtest.h>

#include <cstring>
#include <random>
#include <vector>

namespace braccio::fw {
namespace {

// CRC-16/MCRF4XX bit by bit, written from its definition, to check the byte-wise one.
uint16_t reference_crc(const std::vector<uint8_t>& data) {
  uint16_t crc = 0xffff;
  for (uint8_t byte : data) {
    crc = static_cast<uint16_t>(crc ^ byte);
    for (int bit = 0; bit < 8; ++bit) {
      crc =
          (crc & 1) ? static_cast<uint16_t>((crc >> 1) ^ 0x8408) : static_cast<uint16_t>(crc >> 1);
    }
  }
  return crc;
}

std::vector<uint8_t> block(uint8_t seq, const std::vector<int32_t>& values) {
  BlockWriter writer;
  writer.begin();
  for (int32_t v : values) writer.append(v);
  const uint8_t length = writer.finish(seq);
  return {writer.data(), writer.data() + length};
}

TEST(Crc16, CheckValueOfMcrf4xx) {
  const char* text = "123456789";
  EXPECT_EQ(crc16(reinterpret_cast<const uint8_t*>(text), 9), 0x6F91);
  std::mt19937 rng(7);
  for (int i = 0; i < 200; ++i) {
    std::vector<uint8_t> data(rng() % 60);
    for (auto& b : data) b = static_cast<uint8_t>(rng());
    EXPECT_EQ(crc16(data.data(), static_cast<uint8_t>(data.size())), reference_crc(data));
  }
}

TEST(Vlq, RoundTripsAndUsesKlippersLengths) {
  const struct {
    int32_t value;
    uint8_t bytes;
  } cases[] = {{0, 1},         {-32, 1},       {95, 1},    {96, 2},     {-33, 2},
               {12287, 2},     {-4096, 2},     {12288, 3}, {18000, 3},  {-4097, 3},
               {INT32_MAX, 5}, {INT32_MIN, 5}, {-1, 1},    {1 << 26, 4}};
  for (const auto& c : cases) {
    uint8_t buffer[kVlqMaxBytes];
    EXPECT_EQ(vlq_encode(c.value, buffer), c.bytes) << c.value;
    uint8_t pos = 0;
    int32_t back = 0;
    ASSERT_TRUE(vlq_decode(buffer, c.bytes, &pos, &back)) << c.value;
    EXPECT_EQ(back, c.value);
    EXPECT_EQ(pos, c.bytes);
    pos = 0;
    if (c.bytes > 1) {
      EXPECT_FALSE(vlq_decode(buffer, static_cast<uint8_t>(c.bytes - 1), &pos, &back)) << "cut";
    }
  }
  std::mt19937 rng(3);
  for (int i = 0; i < 10000; ++i) {
    const auto value = static_cast<int32_t>(rng());
    uint8_t buffer[kVlqMaxBytes];
    const uint8_t n = vlq_encode(value, buffer);
    uint8_t pos = 0;
    int32_t back = 0;
    ASSERT_TRUE(vlq_decode(buffer, n, &pos, &back));
    ASSERT_EQ(back, value);
  }
  const uint8_t endless[] = {0x81, 0x81, 0x81, 0x81, 0x81, 0x01};  // six bytes: too long
  uint8_t pos = 0;
  int32_t value = 0;
  EXPECT_FALSE(vlq_decode(endless, sizeof endless, &pos, &value));
}

TEST(BlockWriter, LayoutIsLenSeqPayloadCrcSync) {
  const auto b = block(3, {1, 2});
  ASSERT_EQ(b.size(), 7u);
  EXPECT_EQ(b[0], 7);
  EXPECT_EQ(b[1], 0x13);
  EXPECT_EQ(b[2], 1);
  EXPECT_EQ(b[3], 2);
  const uint16_t crc = reference_crc({b.begin(), b.begin() + 4});
  EXPECT_EQ(b[4], crc >> 8);
  EXPECT_EQ(b[5], crc & 0xff);
  EXPECT_EQ(b[6], kSync);
  EXPECT_EQ(block(0, {}).size(), kBlockMin);
}

TEST(BlockWriter, RefusesAPayloadPastTheBlockLimit) {
  BlockWriter writer;
  writer.begin();
  for (int i = 0; i < 11; ++i) writer.append(INT32_MAX);  // 55 bytes: fits 59
  EXPECT_FALSE(writer.overflow());
  writer.append(INT32_MAX);
  EXPECT_TRUE(writer.overflow());
  EXPECT_EQ(writer.finish(0), 0);
}

// Feeds a byte stream through a scanner the way the firmware's receive loop does.
std::vector<std::vector<uint8_t>> scan_all(const std::vector<uint8_t>& stream, int* bad = nullptr) {
  BlockScanner scanner;
  std::vector<std::vector<uint8_t>> blocks;
  std::vector<uint8_t> buffer;
  for (uint8_t byte : stream) {
    buffer.push_back(byte);
    for (;;) {
      const auto n = static_cast<uint8_t>(std::min<size_t>(buffer.size(), 255));
      const ScanResult r = scanner.scan(buffer.data(), n);
      if (r.kind == ScanKind::kNeedMore) break;
      EXPECT_GT(r.consumed, 0);
      EXPECT_LE(r.consumed, n);
      if (r.kind == ScanKind::kBlock)
        blocks.emplace_back(buffer.begin(), buffer.begin() + r.consumed);
      if (r.bad && bad) ++*bad;
      buffer.erase(buffer.begin(), buffer.begin() + r.consumed);
      if (buffer.empty()) break;
    }
  }
  return blocks;
}

TEST(BlockScanner, FindsBackToBackBlocksAndSkipsSyncBytes) {
  std::vector<uint8_t> stream = {kSync, kSync};
  const auto a = block(0, {5, 6, 7}), b = block(1, {-1000});
  stream.insert(stream.end(), a.begin(), a.end());
  stream.push_back(kSync);
  stream.insert(stream.end(), b.begin(), b.end());
  const auto blocks = scan_all(stream);
  ASSERT_EQ(blocks.size(), 2u);
  EXPECT_EQ(blocks[0], a);
  EXPECT_EQ(blocks[1], b);
}

TEST(BlockScanner, ResynchronisesAfterGarbage) {
  std::vector<uint8_t> stream = {0x01, 0x99, 0x42, 0x13, 0x00};  // no sync byte among them
  const auto a = block(2, {42});
  stream.push_back(kSync);  // the host's resync byte
  stream.insert(stream.end(), a.begin(), a.end());
  int bad = 0;
  const auto blocks = scan_all(stream, &bad);
  ASSERT_EQ(blocks.size(), 1u);
  EXPECT_EQ(blocks[0], a);
  EXPECT_GE(bad, 1);
}

TEST(BlockScanner, FindsTheBlockBehindACorruptedLengthByte) {
  auto a = block(0, {1, 2, 3, 4, 5, 6, 7, 8, 9, 10});
  const auto b = block(1, {77});
  a[0] = 60;  // claims more bytes than it has: the scanner waits, then finds b by its sync
  std::vector<uint8_t> stream = a;
  stream.insert(stream.end(), b.begin(), b.end());
  for (int i = 0; i < 60; ++i) {  // the next good blocks keep coming
    const auto c = block(static_cast<uint8_t>(2 + i), {i});
    stream.insert(stream.end(), c.begin(), c.end());
  }
  const auto blocks = scan_all(stream);
  ASSERT_FALSE(blocks.empty());
  // Only a is lost: the scanner drops through a's own sync byte and finds every later block.
  for (const auto& found : blocks) EXPECT_NE(found, a);
  EXPECT_EQ(blocks.size(), 61u);
}

bool well_formed(const std::vector<uint8_t>& b) {
  if (b.size() < kBlockMin || b.size() > kBlockMax || b[0] != b.size()) return false;
  if ((b[1] & 0xf0) != kSeqDest || b.back() != kSync) return false;
  const uint16_t crc = reference_crc({b.begin(), b.end() - 3});
  return b[b.size() - 3] == (crc >> 8) && b[b.size() - 2] == (crc & 0xff);
}

TEST(BlockScanner, FuzzRandomBytesNeverCrashOrYieldABadBlock) {
  std::mt19937 rng(12345);
  for (int round = 0; round < 200; ++round) {
    std::vector<uint8_t> stream(2000);
    for (auto& b : stream) {
      // Bias towards the bytes that matter (sync, lengths, seq bytes) to reach deep states.
      const uint32_t pick = rng() % 8;
      b = pick == 0   ? kSync
          : pick == 1 ? static_cast<uint8_t>(5 + rng() % 60)
          : pick == 2 ? static_cast<uint8_t>(0x10 | (rng() & 0x0f))
                      : static_cast<uint8_t>(rng());
    }
    for (const auto& found : scan_all(stream)) ASSERT_TRUE(well_formed(found));
  }
}

TEST(BlockScanner, EveryBitFlipOfAGoodStreamIsCaught) {
  std::vector<std::vector<uint8_t>> sent;
  std::vector<uint8_t> stream;
  for (int i = 0; i < 8; ++i) {
    sent.push_back(block(static_cast<uint8_t>(i), {i * 1000, -i, 18000, 9000}));
    stream.insert(stream.end(), sent.back().begin(), sent.back().end());
  }
  for (size_t bit = 0; bit < stream.size() * 8; ++bit) {
    auto corrupted = stream;
    corrupted[bit / 8] = static_cast<uint8_t>(corrupted[bit / 8] ^ (1u << (bit % 8)));
    for (const auto& found : scan_all(corrupted)) {
      ASSERT_TRUE(std::find(sent.begin(), sent.end(), found) != sent.end())
          << "bit " << bit << " gave a block that was never sent";
    }
  }
}

TEST(LinkReceiver, AcksInSequenceNaksOutOfSequenceAndOncePerBadEpisode) {
  LinkReceiver receiver;
  const auto b0 = block(0, {1}), b2 = block(2, {1}), b1 = block(1, {1});
  auto step = receiver.step(b0.data(), static_cast<uint8_t>(b0.size()));
  EXPECT_EQ(step.action, LinkReceiver::Action::kDispatch);
  EXPECT_EQ(step.consumed, b0.size());
  EXPECT_EQ(receiver.expected_seq(), 1);
  step = receiver.step(b2.data(), static_cast<uint8_t>(b2.size()));  // b1 was lost
  EXPECT_EQ(step.action, LinkReceiver::Action::kNak);
  EXPECT_EQ(receiver.expected_seq(), 1);
  EXPECT_EQ(receiver.out_of_sequence(), 1u);
  step = receiver.step(b0.data(), static_cast<uint8_t>(b0.size()));  // an old retransmit
  EXPECT_EQ(step.action, LinkReceiver::Action::kNak);

  const uint8_t garbage[] = {0x02, 0x03, 0x04, 0x05};
  step = receiver.step(garbage, sizeof garbage);
  EXPECT_EQ(step.action, LinkReceiver::Action::kNak);
  EXPECT_EQ(step.consumed, sizeof garbage);
  const uint8_t more_garbage[] = {0x02, 0x03, kSync};
  step = receiver.step(more_garbage, sizeof more_garbage);
  EXPECT_EQ(step.action, LinkReceiver::Action::kNone) << "one NAK per error episode";
  EXPECT_EQ(receiver.naks_sent(), 3u);

  step = receiver.step(b1.data(), static_cast<uint8_t>(b1.size()));
  EXPECT_EQ(step.action, LinkReceiver::Action::kDispatch);
  EXPECT_EQ(receiver.expected_seq(), 2);
  // The 4-bit counter wraps.
  for (int i = 2; i < 18; ++i) {
    const auto b = block(static_cast<uint8_t>(i), {});
    EXPECT_EQ(receiver.step(b.data(), static_cast<uint8_t>(b.size())).action,
              LinkReceiver::Action::kDispatch);
  }
  EXPECT_EQ(receiver.expected_seq(), 18 & kSeqMask);
}

}  // namespace
}  // namespace braccio::fw
