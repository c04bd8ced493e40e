// Every binary says its version and commit (braccio::version, cmake/BraccioVersion.cmake) with
// --version, and the gateway's Welcome says the same.

#include <gtest/gtest.h>

#include <regex>
#include <string>

#include "braccio/client/client.hpp"
#include "braccio/common/build_paths.hpp"
#include "braccio/common/version.hpp"
#include "gateway_process.hpp"
#include "test_support.hpp"

namespace braccio::testing {
namespace {

// "NAME 0.1.0 (4ffff28c0a1b)", "(...-modified)" or "(unknown)".
void expect_version_line(const std::string& line, const std::string& program) {
  const std::regex form(program +
                        R"( [0-9]+\.[0-9]+\.[0-9]+ \(([0-9a-f]{7,40}(-modified)?|unknown)\))");
  EXPECT_TRUE(std::regex_match(line, form)) << line;
  EXPECT_EQ(line, version::line(program));
}

std::string first_line(const std::string& text) { return text.substr(0, text.find('\n')); }

TEST(Version, TheGatewayAndTheCliSayTheirVersionAndCommitAndExitZero) {
  for (const auto& [program, path] : {std::pair{"braccio-gateway", build_paths::gateway()},
                                      std::pair{"braccio", build_paths::cli()}}) {
    const auto [status, out] = run_command(path.string() + " --version");
    EXPECT_EQ(status, 0) << program << ": " << out;
    expect_version_line(first_line(out), program);
  }
}

TEST(Version, TheEmulatorSaysItsVersionToo) {
  if (build_paths::mega_sim().empty()) GTEST_SKIP() << "this build has no braccio-mega-sim";
  const auto [status, out] = run_command(build_paths::mega_sim().string() + " --version");
  EXPECT_EQ(status, 0) << out;
  expect_version_line(first_line(out), "braccio-mega-sim");
}

TEST(Version, TheWelcomeCarriesTheGatewaysVersionLine) {
  GatewayProcess gateway(build_paths::gateway(),
                         (build_paths::config_dir() / "twin-max.yaml").string());
  auto client = Client::connect("127.0.0.1", gateway.port(), "version-test");
  expect_version_line(client->welcome().server_version(), "braccio-gateway");
}

}  // namespace
}  // namespace braccio::testing
