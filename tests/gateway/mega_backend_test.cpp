// The Mega backend's parts that need no firmware: the identify check, its config section, and
// what it reports when the device is not there.

#include "braccio/backends/mega/mega_backend.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <thread>

#include "braccio/backends/backend_config.hpp"
#include "braccio/backends/mega/firmware_identity.hpp"
#include "braccio/common/build_paths.hpp"
#include "braccio/model/arm_model.hpp"

namespace braccio::gateway {
namespace {

TEST(FirmwareIdentity, ThisBuildsFirmwareIsAccepted) {
  EXPECT_EQ(identity_mismatch(expected_identity(), expected_identity()), "");
  EXPECT_EQ(expected_identity().command_hash, fw::kCommandTableHash);
  EXPECT_EQ(expected_identity().frame_period_us, 20000);
}

TEST(FirmwareIdentity, AnotherCommandTableIsRefusedNamingBothHashes) {
  FirmwareIdentity other = expected_identity();
  other.command_hash ^= 0x00010000u;
  const std::string m = identity_mismatch(other, expected_identity());
  ASSERT_FALSE(m.empty());
  char theirs[16], ours[16];
  std::snprintf(theirs, sizeof theirs, "0x%08x", static_cast<unsigned>(other.command_hash));
  std::snprintf(ours, sizeof ours, "0x%08x", static_cast<unsigned>(fw::kCommandTableHash));
  EXPECT_NE(m.find(theirs), std::string::npos) << m;
  EXPECT_NE(m.find(ours), std::string::npos) << m;
  EXPECT_NE(m.find("command table differs"), std::string::npos) << m;
  EXPECT_NE(m.find("flash"), std::string::npos) << m;
}

TEST(FirmwareIdentity, AnotherVersionIsRefusedNamingBoth) {
  FirmwareIdentity other = expected_identity();
  other.version_minor += 1;
  const std::string m = identity_mismatch(other, expected_identity());
  ASSERT_FALSE(m.empty());
  const FirmwareIdentity ours = expected_identity();
  const std::string theirs_text = std::to_string(other.version_major) + "." +
                                  std::to_string(other.version_minor) + "." +
                                  std::to_string(other.version_patch);
  const std::string ours_text = std::to_string(ours.version_major) + "." +
                                std::to_string(ours.version_minor) + "." +
                                std::to_string(ours.version_patch);
  EXPECT_NE(m.find("firmware is " + theirs_text), std::string::npos) << m;
  EXPECT_NE(m.find("speaks " + ours_text), std::string::npos) << m;
  EXPECT_NE(m.find("version differs"), std::string::npos) << m;
}

TEST(FirmwareIdentity, ADifferentFrameOrWindowIsRefused) {
  FirmwareIdentity other = expected_identity();
  other.frame_period_us = 10000;
  EXPECT_NE(identity_mismatch(other, expected_identity()).find("10000 us"), std::string::npos);
  other = expected_identity();
  other.receive_window_bytes = 64;
  EXPECT_NE(identity_mismatch(other, expected_identity()), "");
}

TEST(FirmwareIdentity, IsReadFromTheBannersArguments) {
  fw::Message m;
  m.id = fw::kMsg_banner;
  m.argc = 7;
  const std::int32_t args[] = {1, 2, 3, static_cast<std::int32_t>(0xdeadbeefu), 32, 20000, 120};
  for (int i = 0; i < 7; ++i) m.args[i] = args[i];
  const FirmwareIdentity id = identity_from(m);
  EXPECT_EQ(id.version_major, 1);
  EXPECT_EQ(id.version_minor, 2);
  EXPECT_EQ(id.version_patch, 3);
  EXPECT_EQ(id.command_hash, 0xdeadbeefu);
  EXPECT_EQ(id.queue_capacity, 32);
  EXPECT_EQ(id.frame_period_us, 20000);
  EXPECT_EQ(id.receive_window_bytes, 120);
  EXPECT_EQ(to_string(id), "1.2.3, command table 0xdeadbeef");
}

BackendConfig parse_backend(const std::string& yaml) {
  const ConfigReader reader("test.yaml");
  const YAML::Node root = reader.load(yaml);
  return parse_backend_config(reader, root["backend"], "/etc/braccio/config");
}

std::string error_of(const std::string& yaml) {
  try {
    parse_backend(yaml);
  } catch (const ConfigError& e) {
    return e.what();
  }
  return {};
}

TEST(MegaConfig, TheDeviceIsItsOneRequiredKey) {
  const BackendConfig c = parse_backend("backend: {kind: mega, mega: {device: /dev/ttyACM0}}");
  EXPECT_EQ(c.kind, BackendKind::kMega);
  EXPECT_EQ(c.mega.device, "/dev/ttyACM0");
  EXPECT_FALSE(c.mega.emulator);
  const std::string missing = error_of("backend: {kind: mega, mega: {}}");
  EXPECT_EQ(missing.rfind("test.yaml: backend.mega: missing device", 0), 0u) << missing;
  const std::string no_section = error_of("backend: {kind: mega}");
  EXPECT_EQ(no_section.rfind("test.yaml: backend.mega: missing", 0), 0u) << no_section;
  EXPECT_NE(no_section.find("device"), std::string::npos) << no_section;
  const std::string empty = error_of("backend: {kind: mega, mega: {device: ''}}");
  EXPECT_EQ(empty.rfind("test.yaml: backend.mega.device: ", 0), 0u) << empty;
}

TEST(MegaConfig, UnknownKeysAreRefusedNamingTheAllowedOnes) {
  const std::string typo = error_of("backend: {kind: mega, mega: {devise: /dev/ttyACM0}}");
  EXPECT_EQ(
      typo.rfind("test.yaml: backend.mega.devise: is not a key here: use device, emulator", 0), 0u)
      << typo;
  const std::string pacing = error_of("backend: {kind: mega, mega: {emulator: {pacing: max}}}");
  EXPECT_EQ(pacing.rfind("test.yaml: backend.mega.emulator.pacing: is not a key here: use "
                         "program, elf, record, corrupt_rate, drop_rate, scene",
                         0),
            0u)
      << pacing;
  const std::string both =
      error_of("backend: {kind: mega, mega: {device: /dev/ttyACM0, emulator: {}}}");
  EXPECT_NE(both.find("not both"), std::string::npos) << both;
  // Checked even while the twin is chosen: a typo does not wait for the day it is used.
  EXPECT_NE(error_of("backend: {kind: twin, mega: {baud: 9600}}").find("backend.mega.baud"),
            std::string::npos);
}

TEST(MegaConfig, TheEmulatorIsTheBuildsUnlessGivenRelativeToTheConfig) {
  const std::string none = error_of("backend: {kind: mega, mega: {emulator: {}}}");
  if (none.empty()) {
    const BackendConfig c = parse_backend("backend: {kind: mega, mega: {emulator: {}}}");
    ASSERT_TRUE(c.mega.emulator);
    EXPECT_EQ(c.mega.emulator->program.filename(), "braccio-mega-sim");
    EXPECT_TRUE(c.mega.emulator->program.is_absolute());
    EXPECT_TRUE(c.mega.emulator->elf.empty());
  } else {  // a build without gcc-avr or simavr
    EXPECT_NE(none.find("this build has no braccio-mega-sim"), std::string::npos) << none;
  }
  const BackendConfig given = parse_backend(
      "backend: {kind: mega, mega: {emulator: {program: ../bin/sim, elf: /opt/fw.elf}}}");
  EXPECT_EQ(given.mega.emulator->program, std::filesystem::path("/etc/braccio/bin/sim"));
  EXPECT_EQ(given.mega.emulator->elf, std::filesystem::path("/opt/fw.elf"));
  EXPECT_DOUBLE_EQ(given.mega.emulator->corrupt_rate, 0.0);
  const BackendConfig lossy = parse_backend(
      "backend: {kind: mega, mega: {emulator: {program: /bin/sim, corrupt_rate: 0.01, "
      "drop_rate: 0.02}}}");
  EXPECT_DOUBLE_EQ(lossy.mega.emulator->corrupt_rate, 0.01);
  EXPECT_DOUBLE_EQ(lossy.mega.emulator->drop_rate, 0.02);
  const std::string high =
      error_of("backend: {kind: mega, mega: {emulator: {program: /bin/sim, drop_rate: 0.5}}}");
  EXPECT_EQ(high.rfind("test.yaml: backend.mega.emulator.drop_rate: expected a fraction", 0), 0u)
      << high;
}

TEST(MegaConfig, PreflightAndShadowAreOnUnlessTurnedOffAndTheCellSceneIsAFileOrDefault) {
  const BackendConfig plain = parse_backend("backend: {kind: mega, mega: {device: /dev/ttyACM0}}");
  EXPECT_TRUE(plain.mega.preflight);
  EXPECT_TRUE(plain.mega.cell_scene.empty());
  const BackendConfig off =
      parse_backend("backend: {kind: mega, mega: {device: /dev/ttyACM0, preflight: false}}");
  EXPECT_FALSE(off.mega.preflight);
  const BackendConfig cell =
      parse_backend("backend: {kind: mega, mega: {device: /dev/ttyACM0, cell_scene: default}}");
  EXPECT_EQ(cell.mega.cell_scene.filename(), "default.yaml");
  EXPECT_TRUE(cell.mega.cell_scene.is_absolute());
  EXPECT_TRUE(std::filesystem::is_regular_file(cell.mega.cell_scene));
  EXPECT_TRUE(plain.mega.shadow);
  EXPECT_FALSE(parse_backend("backend: {kind: mega, mega: {device: /dev/ttyACM0, shadow: false}}")
                   .mega.shadow);
  const std::string flag =
      error_of("backend: {kind: mega, mega: {device: /dev/ttyACM0, preflight: maybe}}");
  EXPECT_EQ(flag, "test.yaml: backend.mega.preflight: expected true or false, got 'maybe'");
  const std::string missing =
      error_of("backend: {kind: mega, mega: {device: /dev/ttyACM0, cell_scene: cell.yaml}}");
  EXPECT_EQ(missing.rfind("test.yaml: backend.mega.cell_scene: expected a scene file", 0), 0u)
      << missing;
  EXPECT_NE(missing.find("/etc/braccio/config/cell.yaml is none"), std::string::npos) << missing;
  const std::string typo =
      error_of("backend: {kind: mega, mega: {device: /dev/ttyACM0, preflite: true}}");
  EXPECT_EQ(typo,
            "test.yaml: backend.mega.preflite: is not a key here: use device, emulator, "
            "preflight, cell_scene, shadow");
}

TEST(MegaBackend, AMissingDeviceIsAFaultNamingItAndNothingIsPlayed) {
  const model::ArmModel arm = model::ArmModel::load(braccio::build_paths::urdf());
  MegaBackendConfig config;
  config.device = "/dev/braccio-no-such-port";
  MegaBackend backend(arm, config);
  EXPECT_EQ(backend.capabilities().measured_joints, false);
  EXPECT_EQ(backend.capabilities().grasp_state, false);
  EXPECT_EQ(backend.capabilities().object_poses, false);
  EXPECT_DOUBLE_EQ(backend.servo_frame_s(), 0.020);
  std::vector<BackendState> states;
  std::mutex mutex;
  backend.start([&](const BackendState& s) {
    std::lock_guard lock(mutex);
    states.push_back(s);
  });
  const BackendState s = backend.latest();
  EXPECT_FALSE(s.healthy);
  EXPECT_NE(s.fault.find("cannot open /dev/braccio-no-such-port"), std::string::npos) << s.fault;
  EXPECT_NE(s.fault.find("trying again"), std::string::npos) << s.fault;
  backend.push({{1, {90, 90, 90, 90, 90, 73}}});
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  backend.stop();
  std::lock_guard lock(mutex);
  // Still once a servo frame while unconnected, so that telemetry says why.
  EXPECT_GE(states.size(), 5u);
  for (const BackendState& st : states) {
    EXPECT_FALSE(st.healthy);
    EXPECT_EQ(st.executed_seq, 0u);
  }
}

}  // namespace
}  // namespace braccio::gateway
