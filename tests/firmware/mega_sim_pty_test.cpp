// braccio-mega-sim as the gateway will use it: a process that prints its pty, and the
// firmware answering on that pty as a serial device.

#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <string>
#include <vector>

#include "braccio_fw/commands.h"
#include "braccio_fw/link.h"

namespace braccio::fw {
namespace {

struct SimProcess {
  pid_t pid = -1;
  FILE* out = nullptr;
  explicit SimProcess(const std::vector<std::string>& args) {
    int pipe_fds[2];
    if (pipe(pipe_fds) != 0) return;
    pid = fork();
    if (pid == 0) {
      dup2(pipe_fds[1], STDOUT_FILENO);
      close(pipe_fds[0]);
      std::vector<char*> argv;
      for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
      argv.push_back(nullptr);
      execv(argv[0], argv.data());
      _exit(127);
    }
    close(pipe_fds[1]);
    out = fdopen(pipe_fds[0], "r");
  }
  ~SimProcess() {
    if (pid > 0) {
      kill(pid, SIGTERM);
      int status = 0;
      waitpid(pid, &status, 0);
    }
    if (out) fclose(out);
  }
};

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
  SimProcess sim({BRACCIO_MEGA_SIM, "--pacing", "realtime"});
  ASSERT_NE(sim.out, nullptr);
  char line[256] = {};
  ASSERT_NE(fgets(line, sizeof line, sim.out), nullptr) << "no first line";
  const std::string first = line;
  ASSERT_EQ(first.rfind("pty /dev/", 0), 0u) << first;
  const std::string path = first.substr(4, first.find_last_not_of("\r\n") - 3);
  const int fd = open(path.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK);
  ASSERT_GE(fd, 0) << path;
  Message banner;
  ASSERT_TRUE(read_message(fd, kMsg_banner, 2.0, &banner)) << "no banner on " << path;
  EXPECT_EQ(static_cast<uint32_t>(banner.args[3]), kCommandTableHash);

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
  EXPECT_EQ(static_cast<uint32_t>(reply.args[3]), kCommandTableHash);
  EXPECT_LT(rtt_ms, 100.0);
  std::printf("identify round trip through the pty, paced to the wall clock: %.1f ms\n", rtt_ms);
  close(fd);
}

}  // namespace
}  // namespace braccio::fw
