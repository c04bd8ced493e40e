#include "braccio/server/config.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <unistd.h>

#include "braccio/backends/backend_factory.hpp"
#include "braccio/common/build_paths.hpp"

namespace braccio::gateway {
namespace {

const std::filesystem::path kBase = "/etc/braccio/config";

Config parse(const std::string& yaml) { return parse_config(yaml, kBase, "test.yaml"); }

/// The ConfigError `yaml` gives (empty if it parses).
std::string error_of(const std::string& yaml) {
  try {
    parse(yaml);
  } catch (const ConfigError& e) {
    return e.what();
  }
  return {};
}

// The message names the file and the key, then says what is wrong and what is allowed.
void expect_error(const std::string& yaml, const std::string& key,
                  const std::vector<std::string>& says) {
  const std::string m = error_of(yaml);
  ASSERT_FALSE(m.empty()) << "no error for: " << yaml;
  // The file as a whole ("(file)") is named by the file alone.
  EXPECT_EQ(m.rfind(key == "(file)" ? "test.yaml: " : "test.yaml: " + key + ": ", 0), 0u) << m;
  EXPECT_EQ(m.find("(file)"), std::string::npos) << m;
  for (const std::string& s : says)
    EXPECT_NE(m.find(s), std::string::npos) << m << "\n(" << s << ")";
}

TEST(Config, AnEmptyFileGivesTheDefaults) {
  for (const char* yaml : {"", "# nothing but a comment\n", "~"}) {
    const Config c = parse(yaml);
    EXPECT_EQ(c.source, "test.yaml");
    EXPECT_EQ(c.listen_address, "127.0.0.1");
    EXPECT_EQ(c.port, 7447);
    EXPECT_EQ(c.token, "");
    EXPECT_EQ(c.log_level, "info");
    EXPECT_EQ(c.arm.urdf, braccio::build_paths::urdf());
    EXPECT_EQ(c.backend.kind, BackendKind::kTwin);
    // The build's default scene, next to the URDF in the assets.
    EXPECT_EQ(c.backend.twin.scene,
              braccio::build_paths::urdf().parent_path() / "scenes/default.yaml");
    EXPECT_DOUBLE_EQ(c.backend.twin.pacing, 1.0);
    const LimitsConfig d;
    EXPECT_EQ(c.limits.max_queue_depth, 16u);
    EXPECT_EQ(c.limits.max_frame_bytes, 1u << 20);
    EXPECT_EQ(c.limits.max_pending_events, 1024u);
    EXPECT_DOUBLE_EQ(c.limits.slow_client_grace_s, 1.0);
    EXPECT_DOUBLE_EQ(c.limits.accel_deg_s2, 0.0);
    EXPECT_DOUBLE_EQ(c.limits.default_speed_fraction, 0.6);
    EXPECT_EQ(c.limits.max_trajectory_waypoints, d.max_trajectory_waypoints);
    EXPECT_EQ(c.limits.max_trajectory_samples, d.max_trajectory_samples);
    EXPECT_EQ(c.limits.job_history, d.job_history);
  }
}

TEST(Config, EveryKeyIsRead) {
  const Config c = parse(R"(
listen:
  address: 0.0.0.0
  port: 9001
auth:
  token: s3cret
log:
  level: debug
arm:
  urdf: ../arms/braccio.urdf
backend:
  kind: mega
  twin:
    scene: scenes/table.yaml
    pacing: 2.5
  mega:
    device: /dev/ttyUSB3
limits:
  max_queue_depth: 3
  max_frame_bytes: 4096
  max_pending_events: 64
  slow_client_grace_s: 0.25
  accel_deg_s2: 300
  default_speed_fraction: 0.8
  max_trajectory_waypoints: 50
  max_trajectory_samples: 500
  job_history: 7
)");
  EXPECT_EQ(c.listen_address, "0.0.0.0");
  EXPECT_EQ(c.port, 9001);
  EXPECT_EQ(c.token, "s3cret");
  EXPECT_EQ(c.log_level, "debug");
  EXPECT_EQ(c.arm.urdf, std::filesystem::path("/etc/braccio/arms/braccio.urdf"));
  EXPECT_EQ(c.backend.kind, BackendKind::kMega);
  EXPECT_EQ(c.backend.twin.scene, std::filesystem::path("/etc/braccio/config/scenes/table.yaml"));
  EXPECT_DOUBLE_EQ(c.backend.twin.pacing, 2.5);
  EXPECT_EQ(c.backend.mega.device, "/dev/ttyUSB3");
  EXPECT_EQ(c.limits.max_queue_depth, 3u);
  EXPECT_EQ(c.limits.max_frame_bytes, 4096u);
  EXPECT_EQ(c.limits.max_pending_events, 64u);
  EXPECT_DOUBLE_EQ(c.limits.slow_client_grace_s, 0.25);
  EXPECT_DOUBLE_EQ(c.limits.accel_deg_s2, 300.0);
  EXPECT_DOUBLE_EQ(c.limits.default_speed_fraction, 0.8);
  EXPECT_EQ(c.limits.max_trajectory_waypoints, 50u);
  EXPECT_EQ(c.limits.max_trajectory_samples, 500u);
  EXPECT_EQ(c.limits.job_history, 7u);
}

TEST(Config, PathsMayBeAbsoluteAndPacingHasNames) {
  const Config c = parse(R"(
arm: {urdf: /opt/arm.urdf}
backend: {kind: twin, twin: {scene: /opt/scene.yaml, pacing: max}}
)");
  EXPECT_EQ(c.arm.urdf, std::filesystem::path("/opt/arm.urdf"));
  EXPECT_EQ(c.backend.kind, BackendKind::kTwin);
  EXPECT_EQ(c.backend.twin.scene, std::filesystem::path("/opt/scene.yaml"));
  EXPECT_DOUBLE_EQ(c.backend.twin.pacing, 0.0);
  EXPECT_DOUBLE_EQ(parse("backend: {twin: {pacing: realtime}}").backend.twin.pacing, 1.0);
  // A limit of 0 where 0 means "none" or "the default" is allowed.
  EXPECT_EQ(parse("limits: {job_history: 0}").limits.job_history, 0u);
  EXPECT_DOUBLE_EQ(parse("limits: {default_speed_fraction: 1}").limits.default_speed_fraction, 1.0);
}

TEST(Config, AnInvalidListenOrLogValueNamesTheKey) {
  expect_error("listen: {port: 70000}", "listen.port", {"0..65535", "70000"});
  expect_error("listen: {port: http}", "listen.port", {"whole number"});
  expect_error("listen: {address: [a, b]}", "listen.address", {"string"});
  expect_error("log: {level: loud}", "log.level",
               {"'loud'", "trace", "debug", "info", "warn", "error", "critical", "off"});
}

TEST(Config, AnInvalidBackendValueNamesTheKey) {
  expect_error("backend: {kind: arm}", "backend.kind", {"'arm'", "twin", "mega"});
  expect_error("backend: {twin: {pacing: fast}}", "backend.twin.pacing",
               {"'fast'", "realtime", "max", "0.01..1000"});
  expect_error("backend: {twin: {pacing: -1}}", "backend.twin.pacing",
               {"'-1'", "realtime", "max", "0.01..1000"});
  expect_error("backend: {twin: {pacing: 0}}", "backend.twin.pacing", {"0.01..1000"});
  expect_error("backend: {twin: {urdf: braccio.urdf}}", "backend.twin.urdf", {"arm.urdf"});
  expect_error("backend: {twin: {speed: 2}}", "backend.twin.speed", {"pacing"});
  expect_error("backend: {twin: 5}", "backend.twin", {"mapping"});
}

// arm.calibration: this arm's servo offsets, inline or in a file the config names.
TEST(Config, TheArmsCalibrationIsInlineOrInAFileAndReachesTheModel) {
  const Config inline_one =
      parse("arm: {calibration: {servo_offsets_deg: {M2: -3.25, M6: 1.5}}}");
  EXPECT_EQ(inline_one.arm.servo_offsets_deg, (std::array<double, 6>{0, -3.25, 0, 0, 0, 1.5}));
  EXPECT_TRUE(inline_one.arm.calibration_file.empty());
  const model::ArmModel arm = load_arm(inline_one);
  EXPECT_DOUBLE_EQ(arm.servo_offsets_deg()[1], -3.25);
  EXPECT_DOUBLE_EQ(arm.actuated_joint(1).servo->zero_deg, 86.75);

  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("braccio-calibration-" + std::to_string(getpid()));
  std::filesystem::create_directories(dir);
  std::ofstream(dir / "arm-3.yaml") << "servo_offsets_deg: {M1: 2, M4: -7.5}\n";
  const Config from_file = parse_config("arm: {calibration: arm-3.yaml}", dir, "test.yaml");
  EXPECT_EQ(from_file.arm.calibration_file, dir / "arm-3.yaml");
  EXPECT_EQ(from_file.arm.servo_offsets_deg, (std::array<double, 6>{2, 0, 0, -7.5, 0, 0}));
  // Past the URDF's bound: the file and the key, the channel and the bound.
  std::ofstream(dir / "arm-3.yaml") << "servo_offsets_deg: {M3: 24}\n";
  try {
    load_arm(parse_config("arm: {calibration: arm-3.yaml}", dir, "test.yaml"));
    ADD_FAILURE() << "24 degrees accepted";
  } catch (const ConfigError& e) {
    EXPECT_EQ(std::string(e.what()),
              (dir / "arm-3.yaml").string() +
                  ": servo_offsets_deg: M3's servo offset 24 deg is outside -20..20 deg (past "
                  "that, seat the servo's horn a tooth closer to its zero)");
  }
  std::ofstream(dir / "arm-3.yaml") << "servo_offsets_deg: {M7: 1}\n";
  try {
    parse_config("arm: {calibration: arm-3.yaml}", dir, "test.yaml");
    ADD_FAILURE() << "M7 accepted";
  } catch (const ConfigError& e) {
    EXPECT_EQ(std::string(e.what()), (dir / "arm-3.yaml").string() +
                                         ": servo_offsets_deg.M7: is not a key here: use M1, "
                                         "M2, M3, M4, M5, M6");
  }
  std::filesystem::remove_all(dir);
  expect_error("arm: {calibration: none.yaml}", "arm.calibration",
               {"cannot open the calibration file /etc/braccio/config/none.yaml",
                "No such file"});
  expect_error("arm: {calibration: {offsets: {M1: 1}}}", "arm.calibration.offsets",
               {"servo_offsets_deg"});
  expect_error("arm: {calibration: {servo_offsets_deg: {M2: x}}}",
               "arm.calibration.servo_offsets_deg.M2", {"number"});
  expect_error("arm: {calibration: [1, 2]}", "arm.calibration", {"servo_offsets_deg"});
}

TEST(Config, AnArmDescriptionThatCannotBeOpenedIsNamedWithItsKeyAndTheSystemsReason) {
  try {
    load_arm(parse("arm: {urdf: /nonexistent/braccio.urdf}"));
    ADD_FAILURE() << "no error";
  } catch (const ConfigError& e) {
    EXPECT_EQ(std::string(e.what()),
              "test.yaml: arm.urdf: cannot open the arm description /nonexistent/braccio.urdf: "
              "No such file or directory");
  }
}

TEST(Config, AnInvalidLimitNamesTheKeyAndTheRange) {
  expect_error("limits: {max_frame_bytes: 10}", "limits.max_frame_bytes", {"64..", "10"});
  expect_error("limits: {max_pending_events: 0}", "limits.max_pending_events", {"1..", "got 0"});
  expect_error("limits: {slow_client_grace_s: 0}", "limits.slow_client_grace_s", {"positive"});
  expect_error("limits: {slow_client_grace_s: 1e300}", "limits.slow_client_grace_s", {"0.01..60"});
  expect_error("limits: {accel_deg_s2: 1e-300}", "limits.accel_deg_s2", {"1..1000000"});
  expect_error("limits: {max_trajectory_samples: 0}", "limits.max_trajectory_samples", {"2.."});
  expect_error("limits: {max_trajectory_waypoints: 0}", "limits.max_trajectory_waypoints", {"1.."});
  expect_error("limits: {max_queue_depth: 4000000000}", "limits.max_queue_depth", {"1..10000"});
  expect_error("limits: {unread_timeout_s: 0.5}", "limits.unread_timeout_s", {"1..3600"});
  expect_error("limits: {max_total_pending_bytes: 1000}", "limits.max_total_pending_bytes",
               {"1048576..", "got 1000"});
  expect_error(
      "limits: {max_frame_bytes: 4194304, max_pending_bytes: 16777216, "
      "max_total_pending_bytes: 4194304}",
      "limits.max_total_pending_bytes", {"twice limits.max_frame_bytes"});
  expect_error("limits: {slow_client_grace_s: soon}", "limits.slow_client_grace_s",
               {"number", "soon"});
  expect_error("limits: {accel_deg_s2: -1}", "limits.accel_deg_s2", {"0", "1..1000000"});
  expect_error("limits: {default_speed_fraction: 1.5}", "limits.default_speed_fraction",
               {"[0.01, 1]"});
  expect_error("limits: {default_speed_fraction: 0}", "limits.default_speed_fraction",
               {"positive"});
  expect_error("limits: {max_queue_depth: -1}", "limits.max_queue_depth", {"1..", "-1"});
  // 0 would refuse every job, even on an idle arm.
  expect_error("limits: {max_queue_depth: 0}", "limits.max_queue_depth", {"1..", "0"});
  expect_error("limits: {max_queue_depth: many}", "limits.max_queue_depth",
               {"whole number", "many"});
  expect_error("limits: {max_queue_depth: 2.5}", "limits.max_queue_depth", {"whole number"});
  expect_error("limits: {max_trajectory_waypoints: -3}", "limits.max_trajectory_waypoints",
               {"1.."});
  expect_error("limits: {max_trajectory_samples: x}", "limits.max_trajectory_samples",
               {"whole number"});
  expect_error("limits: {job_history: -1}", "limits.job_history", {"0.."});
}

TEST(Config, AFileThatIsNotAMappingOfSectionsIsRefused) {
  expect_error("- a\n- b\n", "(file)", {"mapping"});
  expect_error("just text", "(file)", {"mapping"});
  expect_error("listen: {port: 1\n", "(file)", {"not valid YAML"});
  expect_error("log: {level: info}\nlimits: {}\nlog: {level: warn}\n", "log",
               {"given twice in one mapping"});
  expect_error("limits: {max_queue_depth: 4, max_queue_depth: 5}", "limits.max_queue_depth",
               {"given twice"});
  expect_error("listen: 5", "listen", {"mapping"});
  expect_error("limits: [1, 2]", "limits", {"mapping"});
  expect_error("backend: twin", "backend", {"mapping"});
  expect_error("arm: braccio.urdf", "arm", {"mapping"});
}

TEST(Config, AMisspeltKeyIsRefusedWithTheKeysAllowed) {
  expect_error("lisen: {port: 1}", "lisen", {"listen", "limits"});
  expect_error("listen: {prot: 1}", "listen.prot", {"address", "port"});
  expect_error("auth: {tokn: x}", "auth.tokn", {"token"});
  expect_error("log: {lvl: info}", "log.lvl", {"level"});
  expect_error("arm: {udrf: a.urdf}", "arm.udrf", {"urdf"});
  expect_error("backend: {knd: twin}", "backend.knd", {"kind", "twin"});
  expect_error("backend: {twin: {sceen: a.yaml}}", "backend.twin.sceen", {"scene", "pacing"});
  expect_error("limits: {max_queue_dept: 3}", "limits.max_queue_dept", {"max_queue_depth"});
}

// A key or value holding control bytes is echoed with them escaped: a NUL would have ended the
// message before the key (the fuzzer found this), an escape sequence would reach the terminal.
TEST(Config, ControlBytesInAKeyOrValueAreEscapedInTheMessage) {
  expect_error(std::string("\"\\0x\": 1"), "\\x00x", {"is not a key here", "listen"});
  expect_error("log: {level: \"in\\0fo\\e[31m\"}", "log.level",
               {"'in\\x00fo\\x1b[31m' is not a level", "trace"});
}

// Faults on demand are off unless the config turns them on; their section is checked as every
// other is.
TEST(Config, FaultInjectionIsOffUnlessTurnedOn) {
  EXPECT_FALSE(parse("").faults.injection);
  EXPECT_FALSE(parse("faults: {injection: false}").faults.injection);
  EXPECT_TRUE(parse("faults: {injection: true}").faults.injection);
  expect_error("faults: {injecton: true}", "faults.injecton", {"injection"});
  expect_error("faults: {injection: maybe}", "faults.injection", {"true"});
  expect_error("faults: on", "faults", {"mapping"});
  expect_error("fault: {injection: true}", "fault", {"faults"});
}

TEST(Config, LoadingReadsTheFileWithPathsRelativeToIt) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() /
      ("braccio_config_test_" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()));
  std::filesystem::create_directories(dir);
  const std::filesystem::path file = dir / "gw.yaml";
  {
    std::ofstream out(file);
    out << "arm: {urdf: arm.urdf}\nlimits: {max_frame_bytes: 5}\n";
  }
  try {
    load_config(file);
    ADD_FAILURE() << "no error";
  } catch (const ConfigError& e) {
    EXPECT_EQ(std::string(e.what()).rfind(file.string() + ": limits.max_frame_bytes: ", 0), 0u)
        << e.what();
  }
  {
    std::ofstream out(file);
    out << "arm: {urdf: arm.urdf}\n";
  }
  const Config c = load_config(file);
  EXPECT_EQ(c.source, file);
  EXPECT_EQ(c.arm.urdf, dir / "arm.urdf");
  std::filesystem::remove_all(dir);
}

TEST(Config, LoadingAMissingFileNamesIt) {
  const std::filesystem::path missing = "/nonexistent/braccio/gateway.yaml";
  try {
    load_config(missing);
    ADD_FAILURE() << "no error";
  } catch (const ConfigError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find(missing.string()), std::string::npos) << m;
    EXPECT_NE(m.find("cannot open"), std::string::npos) << m;
  }
}

// --- What once started silently on nonsense ---------------------------------------------------

std::string load_error(const std::filesystem::path& path) {
  try {
    load_config(path);
  } catch (const ConfigError& e) {
    return e.what();
  }
  return {};
}

TEST(Config, AnEmptyFileOrADirectoryIsNotAConfig) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("braccio-config-test-" + std::to_string(getpid()));
  std::filesystem::create_directories(dir);
  const std::filesystem::path empty = dir / "empty.yaml";
  std::ofstream(empty) << "\n  \n";
  EXPECT_NE(load_error(empty).find("empty"), std::string::npos) << load_error(empty);
  EXPECT_NE(load_error(dir).find("is a directory"), std::string::npos) << load_error(dir);
  std::filesystem::remove_all(dir);
}

TEST(Config, NonsensicalLimitsAndPacingAreRefused) {
  expect_error("backend: {twin: {pacing: 1e-300}}", "backend.twin.pacing", {"0.01..1000"});
  expect_error("backend: {twin: {pacing: 1e9}}", "backend.twin.pacing", {"0.01..1000"});
  expect_error("limits: {default_speed_fraction: 0.001}", "limits.default_speed_fraction",
               {"[0.01, 1]"});
  expect_error("limits: {max_job_duration_s: 0.5}", "limits.max_job_duration_s", {"1..3600"});
  expect_error("limits: {max_job_duration_s: 1e9}", "limits.max_job_duration_s", {"1..3600"});
  EXPECT_DOUBLE_EQ(parse("limits: {max_job_duration_s: 120}").limits.max_job_duration_s, 120.0);
  expect_error("limits: {max_planning_s: 0.01}", "limits.max_planning_s", {"0.1..60"});
  expect_error("limits: {max_planning_s: 600}", "limits.max_planning_s", {"0.1..60"});
  EXPECT_DOUBLE_EQ(parse("limits: {max_planning_s: 2}").limits.max_planning_s, 2.0);
}

TEST(Config, ConnectionLimitsAreReadAndRangeChecked) {
  const Config c = parse(
      "limits: {max_pending_bytes: 4194304, max_connections: 10, hello_timeout_s: 2, "
      "frame_timeout_s: 3}");
  EXPECT_EQ(c.limits.max_pending_bytes, 4194304u);
  EXPECT_EQ(c.limits.max_connections, 10u);
  EXPECT_DOUBLE_EQ(c.limits.hello_timeout_s, 2.0);
  EXPECT_DOUBLE_EQ(c.limits.frame_timeout_s, 3.0);
  expect_error("limits: {max_pending_bytes: 1000}", "limits.max_pending_bytes", {"65536.."});
  expect_error("limits: {max_frame_bytes: 4194304, max_pending_bytes: 4194304}",
               "limits.max_pending_bytes", {"twice", "8388608"});
  expect_error("limits: {max_frame_bytes: 1073741824}", "limits.max_frame_bytes", {"64.."});
  expect_error("limits: {max_connections: 0}", "limits.max_connections", {"1.."});
  expect_error("limits: {hello_timeout_s: 0}", "limits.hello_timeout_s", {"positive"});
  expect_error("limits: {frame_timeout_s: 7200}", "limits.frame_timeout_s", {"3600"});
  expect_error("limits: {job_history: 1000000}", "limits.job_history", {"0..100000"});
  expect_error("limits: {job_history_bytes: 1000}", "limits.job_history_bytes", {"1048576.."});
  EXPECT_EQ(parse("limits: {job_history_bytes: 2097152}").limits.job_history_bytes, 2097152u);
}

TEST(Config, AHostNameIsNotAListenAddress) {
  expect_error("listen: {address: localhost}", "listen.address",
               {"not an IP address", "127.0.0.1"});
  EXPECT_EQ(parse("listen: {address: '::1'}").listen_address, "::1");
}

TEST(Config, LogLevelsAreOneList) {
  for (const char* l : {"trace", "debug", "info", "warn", "error", "critical", "off"})
    EXPECT_TRUE(is_log_level(l)) << l;
  EXPECT_FALSE(is_log_level("warning"));
  EXPECT_FALSE(is_log_level(""));
}

TEST(BackendFactory, KindMegaBuildsTheMegaBackendOnItsDevice) {
  const model::ArmModel arm = model::ArmModel::load(braccio::build_paths::urdf());
  BackendConfig config;
  config.kind = BackendKind::kMega;
  config.mega.device = "/dev/ttyUSB3";
  const std::unique_ptr<Backend> backend = make_backend(config, arm);  // not started: not opened
  EXPECT_EQ(backend->kind(), BackendKind::kMega);
  EXPECT_NE(backend->description().find("/dev/ttyUSB3"), std::string::npos);
  EXPECT_FALSE(backend->capabilities().measured_joints);
}

// --- The command line's changes (--set, --scene) and the shipped configs by name ------------

Config parse_with(const std::string& yaml, LoadOptions options) {
  return parse_config(yaml, kBase, "test.yaml", options);
}

LoadOptions setting(std::vector<std::string> set) {
  LoadOptions o;
  o.set = std::move(set);
  return o;
}

LoadOptions with_scene(const std::filesystem::path& scene) {
  LoadOptions o;
  o.scene = scene;
  return o;
}

std::string error_with(const std::string& yaml, LoadOptions options) {
  try {
    parse_with(yaml, std::move(options));
  } catch (const ConfigError& e) {
    return e.what();
  }
  return {};
}

TEST(ConfigSet, AValueIsWrittenAsIfTheFileSaidItAndSectionsAreMadeOnTheWay) {
  const Config c = parse_with("web: {enabled: true, port: 0}\n",
                              setting({"web.enabled=false", "journal.state_dir=/tmp/state",
                                       "limits.max_queue_depth=3", "backend.twin.pacing=max"}));
  EXPECT_FALSE(c.web.enabled);
  EXPECT_EQ(c.web.port, 0);  // the rest of the section is kept
  EXPECT_EQ(c.journal.state_dir, "/tmp/state");
  EXPECT_EQ(c.limits.max_queue_depth, 3u);
  EXPECT_EQ(c.backend.twin.pacing, 0.0);  // max
  // On an empty file too; a relative path is relative to the file, as written in it.
  EXPECT_EQ(parse_with("", setting({"journal.state_dir=state"})).journal.state_dir,
            kBase / "state");
}

TEST(ConfigSet, AWrongValueIsTheFilesErrorAndABadAssignmentSaysTheForm) {
  const std::string range = error_with("", setting({"limits.max_queue_depth=0"}));
  EXPECT_EQ(range.rfind("test.yaml: limits.max_queue_depth: ", 0), 0u) << range;
  const std::string typo = error_with("", setting({"web.enabeld=false"}));
  EXPECT_NE(typo.find("web.enabeld"), std::string::npos) << typo;
  for (const std::string bad : {"web.enabled", "=1", "web..port=1", ".web=1"}) {
    const std::string m = error_with("", setting({bad}));
    EXPECT_NE(m.find("give KEY=VALUE"), std::string::npos) << bad << ": " << m;
  }
  const std::string into_value = error_with("log: {level: warn}\n", setting({"log.level.x=1"}));
  EXPECT_NE(into_value.find("log.level is a value in the file, not a section"), std::string::npos)
      << into_value;
  const std::string not_yaml = error_with("", setting({"web.allowed_hosts=[a"}));
  EXPECT_NE(not_yaml.find("the value is not YAML"), std::string::npos) << not_yaml;
}

TEST(ConfigScene, TheSceneIsTheTwinsOrOnTheMegaTheCellAndAnEmulatorsPhysics) {
  const std::filesystem::path scene =
      braccio::build_paths::config_dir().parent_path() / "scenes" / "default.yaml";
  EXPECT_EQ(parse_with("", with_scene(scene)).backend.twin.scene, scene);
  const Config sim = parse_with("backend: {kind: mega, mega: {emulator: {}}}\n", with_scene(scene));
  EXPECT_EQ(sim.backend.mega.cell_scene, scene);
  EXPECT_TRUE(sim.backend.mega.emulator->scene.empty()) << "no physics is made by a scene";
  const Config physics =
      parse_with("backend: {kind: mega, mega: {emulator: {scene: default}}}\n", with_scene(scene));
  EXPECT_EQ(physics.backend.mega.cell_scene, scene);
  EXPECT_EQ(physics.backend.mega.emulator->scene, scene);
}

TEST(ConfigShipped, AShippedConfigIsFoundByNameAndAnUnknownNameListsThem) {
  const std::vector<std::string> names = shipped_config_names();
  for (const char* expected : {"mega", "mega-physics", "mega-sim", "twin", "twin-max"}) {
    EXPECT_NE(std::find(names.begin(), names.end(), expected), names.end()) << expected;
  }
  EXPECT_EQ(find_config("mega-sim"), braccio::build_paths::config_dir() / "mega-sim.yaml");
  EXPECT_EQ(find_config("./gw.yaml"), "./gw.yaml") << "a path is left to load_config";
  try {
    find_config("megasim");
    ADD_FAILURE() << "no error";
  } catch (const ConfigError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("megasim: no such file, nor a shipped config (mega, mega-physics"),
              std::string::npos)
        << m;
  }
}

TEST(ConfigShipped, ARealArmWithoutTokensIsDescribedButNotStarted) {
  const std::filesystem::path mega = find_config("mega");
  EXPECT_THROW(load_config(mega), ConfigError);
  LoadOptions describing;
  describing.require_credentials = false;
  const Config c = load_config(mega, describing);
  EXPECT_TRUE(drives_real_arm(c));
}

}  // namespace
}  // namespace braccio::gateway
