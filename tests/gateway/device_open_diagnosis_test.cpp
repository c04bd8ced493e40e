// A serial device that cannot be opened: the reason and what to do, from fake system facts for
// each kind and from the real system (a missing path, a file this process may not open, a pty
// this process holds), and the pace of the attempts and of what is logged.

#include "braccio/backends/mega/device_open_diagnosis.hpp"

#include <fcntl.h>
#include <grp.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <mutex>
#include <thread>

#include "braccio/backends/mega/mega_backend.hpp"
#include "braccio/common/build_paths.hpp"
#include "braccio/model/arm_model.hpp"

namespace braccio::gateway {
namespace {

const std::string kKey = "backend.mega.device";

struct FakeFacts final : DeviceFacts {
  std::vector<std::string> devices;
  std::optional<DeviceAccess> access;
  std::vector<DeviceHolder> holders;
  std::vector<std::string> serial_devices() const override { return devices; }
  std::optional<DeviceAccess> access_of(const std::string&) const override { return access; }
  std::vector<DeviceHolder> holders_of(const std::string&) const override { return holders; }
};

bool has(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

void expect_mentions(const std::string& text, std::initializer_list<const char*> parts) {
  for (const char* part : parts)
    EXPECT_TRUE(has(text, part)) << "no \"" << part << "\" in " << text;
}

OpenDiagnosis diagnosed(int error, const FakeFacts& facts = {}) {
  return diagnose_open_failure("/dev/ttyACM0", error, "x", kKey, facts);
}

TEST(DeviceOpenDiagnosis, NoSuchDeviceListsThoseThatExistTheCableAndTheKey) {
  FakeFacts facts;
  facts.devices = {"/dev/serial/by-id/usb-1a86_USB_Serial-if00-port0", "/dev/ttyUSB0"};
  for (const int error : {ENOENT, ENODEV, ENXIO}) {
    const OpenDiagnosis d = diagnosed(error, facts);
    EXPECT_EQ(d.kind, OpenFailure::kNoSuchDevice);
    EXPECT_EQ(d.reason,
              "cannot open /dev/ttyACM0: no such device (present: "
              "/dev/serial/by-id/usb-1a86_USB_Serial-if00-port0, /dev/ttyUSB0)");
    EXPECT_TRUE(d.explanation.rfind(d.reason, 0) == 0) << d.explanation;
    expect_mentions(d.explanation, {"plugged in", "cable", "backend.mega.device"});
  }
}

TEST(DeviceOpenDiagnosis, NoSuchDeviceAndNoneAtAllSaysSo) {
  const OpenDiagnosis d = diagnosed(ENOENT);
  EXPECT_EQ(d.reason, "cannot open /dev/ttyACM0: no such device (no serial device present)");
  expect_mentions(d.explanation, {"No serial device is present"});
}

TEST(DeviceOpenDiagnosis, PermissionDeniedNamesTheGroupTheUserAndTheFix) {
  FakeFacts facts;
  facts.access = DeviceAccess{"dialout", "alice", false, false};
  for (const int error : {EACCES, EPERM}) {
    const OpenDiagnosis d = diagnosed(error, facts);
    EXPECT_EQ(d.kind, OpenFailure::kPermissionDenied);
    EXPECT_EQ(d.reason,
              "cannot open /dev/ttyACM0: permission denied (group dialout; user alice is not "
              "in it)");
    expect_mentions(d.explanation, {"sudo usermod -aG dialout alice", "new login", "udev rule"});
  }
}

// The other cases, one a row: the facts, the reason, and what the explanation must (and must
// not) say.
struct DiagnosisCase {
  std::string name;
  int error = 0;
  FakeFacts facts;
  std::string reason;
  std::vector<const char*> mentions;
  const char* not_mentioned = nullptr;
};

FakeFacts with_access(bool process_in_group, bool user_listed_in_group) {
  FakeFacts facts;
  facts.access = DeviceAccess{"dialout", "alice", process_in_group, user_listed_in_group};
  return facts;
}

FakeFacts with_holders(std::vector<DeviceHolder> holders) {
  FakeFacts facts;
  facts.holders = std::move(holders);
  return facts;
}

std::vector<DiagnosisCase> diagnosis_cases() {
  return {
      {"AddedToTheGroupButNotLoggedInAgain",
       EACCES,
       with_access(false, true),
       "cannot open /dev/ttyACM0: permission denied (group dialout; user alice is not in it)",
       {"log in again"},
       "usermod"},
      {"InTheGroupYetRefusedPointsAtTheMode",
       EACCES,
       with_access(true, true),
       "cannot open /dev/ttyACM0: permission denied (group dialout; user alice is in it)",
       {"ls -l /dev/ttyACM0"}},
      {"PermissionDeniedWithAnUnreadableGroup",
       EACCES,
       {},
       "cannot open /dev/ttyACM0: permission denied",
       {"dialout", "udev rule"}},
      {"BusyNamesTheProcessesHoldingIt",
       EBUSY,
       with_holders({{4242, "minicom -D /dev/ttyACM0"}, {4343, "[ModemManager]"}}),
       "cannot open /dev/ttyACM0: busy, held by pid 4242 (minicom -D /dev/ttyACM0), pid 4343 "
       "([ModemManager])",
       {"Stop it"}},
      {"BusyWithNoHolderInSightSaysHowToLook",
       EBUSY,
       {},
       "cannot open /dev/ttyACM0: busy (no process found holding it)",
       {"fuser -v /dev/ttyACM0", "Stop it"}},
  };
}

void PrintTo(const DiagnosisCase& c, std::ostream* out) { *out << c.name; }

class DeviceOpenDiagnosisCase : public testing::TestWithParam<DiagnosisCase> {};

TEST_P(DeviceOpenDiagnosisCase, SaysWhyAndWhatToDo) {
  const DiagnosisCase& c = GetParam();
  const OpenDiagnosis d = diagnosed(c.error, c.facts);
  EXPECT_EQ(d.reason, c.reason);
  EXPECT_TRUE(d.explanation.rfind(d.reason, 0) == 0) << d.explanation;
  for (const char* part : c.mentions) expect_mentions(d.explanation, {part});
  if (c.not_mentioned) {
    EXPECT_FALSE(has(d.explanation, c.not_mentioned)) << d.explanation;
  }
}

INSTANTIATE_TEST_SUITE_P(Each, DeviceOpenDiagnosisCase, testing::ValuesIn(diagnosis_cases()),
                         [](const testing::TestParamInfo<DiagnosisCase>& param) {
                           return param.param.name;
                         });

TEST(DeviceOpenDiagnosis, AnotherErrorKeepsItsOwnMessage) {
  const OpenDiagnosis d =
      diagnose_open_failure("/dev/ttyACM0", EIO, "Input/output error", kKey, FakeFacts{});
  EXPECT_EQ(d.kind, OpenFailure::kOther);
  EXPECT_EQ(d.reason, "cannot open /dev/ttyACM0: Input/output error");
}

// ----- the real system

int open_errno(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK);
  if (fd >= 0) {
    ::close(fd);
    return 0;
  }
  return errno;
}

std::filesystem::path fresh_temp_dir(const std::string& name) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / (name + "-" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

TEST(DeviceOpenDiagnosisOnThisSystem, AMissingPathIsNoSuchDevice) {
  const std::filesystem::path dir = fresh_temp_dir("braccio-open-missing");
  const std::string path = (dir / "ttyACM9").string();
  const int error = open_errno(path);
  ASSERT_EQ(error, ENOENT);
  const OpenDiagnosis d = diagnose_open_failure(path, error, "x", kKey, system_device_facts());
  EXPECT_EQ(d.kind, OpenFailure::kNoSuchDevice);
  EXPECT_TRUE(d.reason.rfind("cannot open " + path + ": no such device (", 0) == 0) << d.reason;
  std::filesystem::remove_all(dir);
}

TEST(DeviceOpenDiagnosisOnThisSystem, TheMegaBackendReportsAMissingDevicesReasonInItsState) {
  const std::filesystem::path dir = fresh_temp_dir("braccio-open-backend");
  const model::ArmModel arm = model::ArmModel::load(braccio::build_paths::urdf());
  MegaBackendConfig config;
  config.device = (dir / "ttyACM9").string();
  MegaBackend backend(arm, config);
  backend.start([](const BackendState&) {});
  const BackendState s = backend.latest();
  backend.stop();
  EXPECT_FALSE(s.healthy);
  EXPECT_TRUE(has(s.fault, "cannot open " + config.device + ": no such device (")) << s.fault;
  EXPECT_TRUE(has(s.fault, "trying again in 1 s")) << s.fault;
  std::filesystem::remove_all(dir);
}

// Root opens any file whatever its mode, so as root a child process drops to nobody first.
TEST(DeviceOpenDiagnosisOnThisSystem, AFileThisProcessMayNotOpenIsPermissionDenied) {
  const std::filesystem::path dir = fresh_temp_dir("braccio-open-denied");
  std::filesystem::permissions(dir, std::filesystem::perms::all);  // uid 65534 reaches the file
  const std::string path = (dir / "ttyACM9").string();
  std::ofstream(path).put('x');
  ::chmod(path.c_str(), 0);
  int pipe_fds[2];
  ASSERT_EQ(::pipe(pipe_fds), 0);
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    ::close(pipe_fds[0]);
    char verdict = 's';  // skipped: cannot drop root
    if (::geteuid() != 0 ||
        (::setgroups(0, nullptr) == 0 && ::setgid(65534) == 0 && ::setuid(65534) == 0)) {
      const int error = open_errno(path);
      const OpenDiagnosis d = diagnose_open_failure(path, error, "x", kKey, system_device_facts());
      verdict = d.kind == OpenFailure::kPermissionDenied &&
                        has(d.reason, "cannot open " + path + ": permission denied (group ") &&
                        has(d.reason, "is not in it)") && has(d.explanation, "usermod -aG")
                    ? 'y'
                    : 'n';
    }
    if (::write(pipe_fds[1], &verdict, 1) != 1) ::_exit(3);
    ::_exit(0);
  }
  ::close(pipe_fds[1]);
  char verdict = '?';
  const ssize_t got = ::read(pipe_fds[0], &verdict, 1);
  ::close(pipe_fds[0]);
  int status = 0;
  ::waitpid(child, &status, 0);
  std::filesystem::remove_all(dir);
  ASSERT_EQ(got, 1);
  if (verdict == 's') GTEST_SKIP() << "running as root and cannot drop to uid 65534";
  EXPECT_EQ(verdict, 'y');
}

TEST(DeviceOpenDiagnosisOnThisSystem, APtyHeldByThisProcessNamesItsPid) {
  const int master = ::posix_openpt(O_RDWR | O_NOCTTY);
  ASSERT_GE(master, 0);
  ASSERT_EQ(::grantpt(master), 0);
  ASSERT_EQ(::unlockpt(master), 0);
  const std::string pty = ::ptsname(master);
  const int held = ::open(pty.c_str(), O_RDWR | O_NOCTTY);
  ASSERT_GE(held, 0);
  const std::vector<DeviceHolder> holders = system_device_facts().holders_of(pty);
  bool found = false;
  for (const DeviceHolder& h : holders) {
    if (h.pid != ::getpid()) continue;
    found = true;
    EXPECT_TRUE(has(h.command_line, "gateway_backends_test")) << h.command_line;
  }
  EXPECT_TRUE(found) << "pid " << ::getpid() << " holds " << pty;
  const OpenDiagnosis d = diagnose_open_failure(pty, EBUSY, "x", kKey, system_device_facts());
  EXPECT_TRUE(has(d.reason, "held by pid " + std::to_string(::getpid()) + " (")) << d.reason;
  ::close(held);
  ::close(master);
}

// ----- the pace

TEST(OpenRetryPacer, TheSameReasonIsToldInFullOnceThenBacksOffWithAShortLineEvery30s) {
  OpenRetryPacer pacer;
  double now = 100.0;
  std::vector<double> delays;
  std::vector<double> still_at;
  OpenRetryPacer::Step first = pacer.failed("cannot open A: no such device", now);
  EXPECT_EQ(first.log, OpenRetryPacer::Log::kFull);
  delays.push_back(first.retry_in_s);
  now += first.retry_in_s;
  while (now < 200.0) {
    const OpenRetryPacer::Step step = pacer.failed("cannot open A: no such device", now);
    EXPECT_NE(step.log, OpenRetryPacer::Log::kFull);
    if (step.log == OpenRetryPacer::Log::kStill) still_at.push_back(now);
    delays.push_back(step.retry_in_s);
    now += step.retry_in_s;
  }
  ASSERT_GE(delays.size(), 6u);
  EXPECT_EQ((std::vector<double>(delays.begin(), delays.begin() + 6)),
            (std::vector<double>{1, 2, 5, 10, 10, 10}));
  // Attempts at 100, 101, 103, 108, 118, 128, 138, ...: short lines at 138, 168, 198.
  EXPECT_EQ(still_at, (std::vector<double>{138, 168, 198}));
}

TEST(OpenRetryPacer, ANewReasonIsToldInFullAndStartsTheBackOffOver) {
  OpenRetryPacer pacer;
  pacer.failed("no such device", 0);
  pacer.failed("no such device", 1);
  EXPECT_EQ(pacer.failed("no such device", 3).retry_in_s, 5.0);
  const OpenRetryPacer::Step changed = pacer.failed("permission denied", 8);
  EXPECT_EQ(changed.log, OpenRetryPacer::Log::kFull);
  EXPECT_EQ(changed.retry_in_s, 1.0);
  EXPECT_EQ(changed.attempts, 1u);
}

TEST(OpenRetryPacer, OpeningSaysWhatHadFailedOnceAndStartsOver) {
  OpenRetryPacer pacer;
  EXPECT_FALSE(pacer.opened(0).has_value());
  pacer.failed("no such device", 10);
  pacer.failed("permission denied", 11);
  const std::optional<OpenRetryPacer::Recovery> r = pacer.opened(12.5);
  ASSERT_TRUE(r.has_value());
  EXPECT_EQ(r->attempts, 2u);
  EXPECT_DOUBLE_EQ(r->failing_for_s, 2.5);
  EXPECT_EQ(r->last_reason, "permission denied");
  EXPECT_FALSE(pacer.opened(13).has_value());
  EXPECT_EQ(pacer.failed("no such device", 20).log, OpenRetryPacer::Log::kFull);
}

}  // namespace
}  // namespace braccio::gateway
