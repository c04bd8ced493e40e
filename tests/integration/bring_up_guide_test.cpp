// docs/bring-up.md as a new owner follows it, on the emulator: every `sh` block of the guide,
// in order, run as one bash script with CONFIG set to mega.yaml whose serial device is the
// firmware ELF in simavr (emulator: {}), so that each command the guide gives works as written
// and prints what the guide says it prints.

#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>

#include "braccio/common/build_paths.hpp"
#include "test_support.hpp"

namespace {

using braccio::build_paths::source_dir;

std::string read_file(const std::filesystem::path& path) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

/// The bodies of the fenced blocks whose info string is exactly `lang`, in order.
std::vector<std::string> fenced_blocks(const std::string& markdown, const std::string& lang) {
  std::vector<std::string> blocks;
  std::istringstream in(markdown);
  std::string line, body;
  bool inside = false, wanted = false;
  while (std::getline(in, line)) {
    if (line.rfind("```", 0) == 0) {
      if (!inside) {
        inside = true;
        wanted = line.substr(3) == lang;
        body.clear();
      } else {
        inside = false;
        if (wanted) blocks.push_back(body);
      }
      continue;
    }
    if (inside) body += line + "\n";
  }
  return blocks;
}

/// A TCP port free on the loopback now (bound and released).
int free_port() {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a);
  socklen_t n = sizeof a;
  getsockname(fd, reinterpret_cast<sockaddr*>(&a), &n);
  close(fd);
  return ntohs(a.sin_port);
}

TEST(BringUpGuide, EveryShellBlockRunsInOrderOnTheEmulator) {
  const std::string guide = read_file(source_dir() / "docs/bring-up.md");
  const std::vector<std::string> blocks = fenced_blocks(guide, "sh");
  ASSERT_GE(blocks.size(), 6u) << "docs/bring-up.md lost its sh blocks";
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("braccio-bring-up-" + std::to_string(getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);

  // mega.yaml as the guide's reader has it, its device the emulator, on a port of its own.
  const int port = free_port();
  std::string config = read_file(source_dir() / "assets/config/mega.yaml");
  config = std::regex_replace(config, std::regex("\n    device: [^\n]*"), "\n    emulator: {}");
  config =
      std::regex_replace(config, std::regex("\n  port: 7447"), "\n  port: " + std::to_string(port));
  ASSERT_NE(config.find("emulator: {}"), std::string::npos);
  std::ofstream(dir / "mega-emulated.yaml") << config;

  std::ofstream script(dir / "guide.sh");
  script << "set -euo pipefail\n"
         << "trap 'kill $(jobs -p) 2>/dev/null || true' EXIT\n"
         << "export BRACCIO_SOURCE=" << source_dir().string() << "\n"
         << "export ARM_DIR=" << (dir / "arm-1").string() << "\n"
         << "export CONFIG=" << (dir / "mega-emulated.yaml").string() << "\n"
         << "export BRACCIO_PORT=" << port << "\n";
  for (const std::string& block : blocks) script << block;
  script.close();

  const auto [status, output] =
      braccio::testing::run_command("timeout 300 bash " + (dir / "guide.sh").string());
  std::printf("%s", output.c_str());  // what the guide's reader sees (ctest -V)
  EXPECT_EQ(status, 0) << "\n--- the gateway's log:\n" << read_file(dir / "arm-1/gateway.log");
  // What the guide says each step shows. "calibrated +1.00": the firmware took M1's offset (one
  // that had not would not be driven, and the jobs after it would fail).
  for (const char* says : {"link up, round trip", "calibrated +0.00",
                           "written to " /* the calibration */, "calibrated +1.00", "e-stop: SET",
                           "ESTOP_ACTIVE", "e-stop: clear", "mm from the place point"}) {
    EXPECT_NE(output.find(says), std::string::npos) << "no '" << says << "' in:\n" << output;
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
