// braccio/client/testing.hpp, the users' GoogleTest helper, where it must refuse or isolate: a
// real arm without BRACCIO_ALLOW_HARDWARE, a config that is not there, and a config with a
// journal and a web port of its own (the test's gateway takes neither). Its happy path is the
// client's example (gateway/client/examples), run in CTest on the twin and the emulator.

#include "braccio/client/testing.hpp"
#include "braccio/common/build_paths.hpp"

#include <gtest/gtest.h>
#include <stdlib.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <string>

namespace {

using braccio::testing::Gateway;

Gateway::Options on(const std::string& config) {
  Gateway::Options o;
  o.config = config;
  o.executable = braccio::build_paths::gateway().string();
  return o;
}

std::string start_error(const Gateway::Options& options) {
  try {
    Gateway gateway(options);
  } catch (const std::exception& e) {
    return e.what();
  }
  return {};
}

TEST(ClientTesting, ARealArmIsRefusedBeforeAnythingStartsUnlessAllowed) {
  ::unsetenv("BRACCIO_ALLOW_HARDWARE");
  const std::string m = start_error(on("mega"));
  EXPECT_NE(m.find("real arm"), std::string::npos) << m;
  EXPECT_NE(m.find("BRACCIO_ALLOW_HARDWARE=1"), std::string::npos) << m;
  // Allowed, the gateway itself still wants the credential a real arm needs.
  ::setenv("BRACCIO_ALLOW_HARDWARE", "1", 1);
  const std::string allowed = start_error(on("mega"));
  ::unsetenv("BRACCIO_ALLOW_HARDWARE");
  EXPECT_NE(allowed.find("auth.tokens"), std::string::npos) << allowed;
}

TEST(ClientTesting, AConfigThatIsNotThereSaysWhichAreShipped) {
  const std::string m = start_error(on("megasim"));
  EXPECT_NE(m.find("megasim: no such file, nor a shipped config (mega, mega-physics, mega-sim"),
            std::string::npos)
      << m;
}

TEST(ClientTesting, TheTestsGatewayHasItsOwnJournalAndNoWebPort) {
  const std::filesystem::path dir = std::filesystem::temp_directory_path() /
                                    ("braccio-client-testing-" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const std::filesystem::path fixed = dir / "fixed-state";
  std::ofstream(dir / "gw.yaml") << "log: {level: warn}\njournal: {state_dir: " << fixed.string()
                                 << "}\nweb: {enabled: true, port: 7448}\n"
                                 << "backend: {kind: twin}\n";
  {
    Gateway gateway(on((dir / "gw.yaml").string()));
    EXPECT_TRUE(gateway.description().journal);
    const auto& argv = gateway.command();
    EXPECT_NE(std::find(argv.begin(), argv.end(), "web.enabled=false"), argv.end());
    auto client = gateway.connect("client-testing");
    EXPECT_EQ(client->welcome().backend(), braccio::v1::BACKEND_KIND_TWIN);
    EXPECT_EQ(gateway.stop(), 0);
  }
  EXPECT_FALSE(std::filesystem::exists(fixed)) << "the config's own state_dir was used";
  std::filesystem::remove_all(dir);
}

}  // namespace
