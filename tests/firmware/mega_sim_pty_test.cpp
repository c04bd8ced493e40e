// braccio-mega-sim as the gateway will use it: a process that prints its pty, and the
// firmware answering on that pty as a serial device.

#include <fcntl.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <optional>
#include <string>
#include <vector>

#include "braccio/common/build_paths.hpp"
#include "braccio_fw/commands.h"
#include "braccio_fw/link.h"
#include "support/child_process.hpp"
#include "time_scale.hpp"

namespace braccio::fw {
namespace {

using braccio::testing::ChildProcess;

// Reads blocks from fd until one carries message `id` or `timeout_s` passes.
bool read_message(int fd, uint8_t id, double timeout_s, Message* found) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  std::vector<uint8_t> rx;
  BlockScanner scanner;
  while (std::chrono::steady_clock::now() < end) {
    uint8_t buffer[256];
    const ssize_t n = read(fd, buffer, sizeof buffer);
    if (n > 0) rx.insert(rx.end(), buffer, buffer + n);
    if (n <= 0) usleep(1000);
    for (;;) {
      const ScanResult r =
          scanner.scan(rx.data(), static_cast<uint8_t>(std::min<size_t>(rx.size(), 255)));
      if (r.kind == ScanKind::kNeedMore) break;
      uint8_t pos = 0;
      Message m;
      if (r.kind == ScanKind::kBlock &&
          decode_message(rx.data() + kBlockHeader, r.payload_len, &pos, &m) ==
              DecodeResult::kMessage &&
          m.id == id) {
        *found = m;
        return true;
      }
      rx.erase(rx.begin(), rx.begin() + r.consumed);
    }
  }
  return false;
}

TEST(MegaSimProcess, AnswersIdentifyOnItsPseudoTerminal) {
  ChildProcess sim({braccio::build_paths::mega_sim().string(), "--pacing", "realtime"});
  const std::optional<std::string> line =
      sim.read_line(braccio::testing::scaled(std::chrono::seconds(10)));
  ASSERT_TRUE(line) << "no first line";
  const std::string first = *line;
  ASSERT_EQ(first.rfind("pty /dev/", 0), 0u) << first;
  const std::string path = first.substr(4, first.find_last_not_of("\r\n") - 3);
  const int fd = open(path.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK);
  ASSERT_GE(fd, 0) << path;
  Message banner;
  ASSERT_TRUE(read_message(fd, kMsg_banner, 2.0, &banner)) << "no banner on " << path;
  EXPECT_EQ(static_cast<uint32_t>(banner.args[banner_args::command_hash]), kCommandTableHash);

  BlockWriter writer;
  writer.begin();
  encode_message(writer, kMsg_identify, nullptr, 0);
  const uint8_t length = writer.finish(0);
  const auto sent = std::chrono::steady_clock::now();
  ASSERT_EQ(write(fd, writer.data(), length), length);
  Message reply;
  ASSERT_TRUE(read_message(fd, kMsg_identify_reply, 2.0, &reply));
  const double rtt_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - sent).count();
  EXPECT_EQ(static_cast<uint32_t>(reply.args[identify_reply_args::command_hash]),
            kCommandTableHash);
  EXPECT_LT(rtt_ms, 100.0);
  std::printf("identify round trip through the pty, paced to the wall clock: %.1f ms\n", rtt_ms);
  close(fd);
}

}  // namespace
}  // namespace braccio::fw
