#pragma once
// Why a serial device cannot be opened, for a person, and how often to say so. The open's errno
// is classified (no such device, permission denied, busy, anything else) and told with what the
// system can say of it (the serial devices present, the device's group and this process's, the
// processes holding it) and what to do. diagnose_open_failure() is pure: the system's facts come
// through DeviceFacts, whose real implementation is system_device_facts(). OpenRetryPacer says
// when to try again and what to log while the same failure repeats.

#include <array>
#include <cstddef>
#include <optional>
#include <string>
#include <vector>

namespace braccio::gateway {

/// A process that has the device open.
struct DeviceHolder {
  int pid = 0;
  std::string command_line;  // its arguments joined by spaces ("[comm]" when it has none)
};

/// Who may open a device: its group, and whether this process is in it.
struct DeviceAccess {
  std::string group;                  // the device's group's name ("dialout"), or its gid
  std::string user;                   // this process's effective user's name, or its uid
  bool process_in_group = false;      // among this process's groups now (getgroups)
  bool user_listed_in_group = false;  // in the group database (a usermod not yet logged in)
};

/// What the system can tell about serial devices; every call is a fresh look.
class DeviceFacts {
 public:
  virtual ~DeviceFacts() = default;
  /// The serial devices present, sorted: /dev/ttyACM*, /dev/ttyUSB*, /dev/braccio,
  /// /dev/serial/by-id/*.
  virtual std::vector<std::string> serial_devices() const = 0;
  /// The group of `path` (following links) and this process's membership; nullopt when `path`
  /// cannot be stat'ed.
  virtual std::optional<DeviceAccess> access_of(const std::string& path) const = 0;
  /// The processes this one may see that have `path` (or what it links to) open.
  virtual std::vector<DeviceHolder> holders_of(const std::string& path) const = 0;
};

/// The real system's facts: /dev, stat, getgroups and the group database, /proc/*/fd.
const DeviceFacts& system_device_facts();

enum class OpenFailure { kNoSuchDevice, kPermissionDenied, kBusy, kOther };

struct OpenDiagnosis {
  OpenFailure kind = OpenFailure::kOther;
  /// One line, for the backend's state and the repeats: "cannot open /dev/ttyACM0: no such
  /// device (present: /dev/ttyUSB0)".
  std::string reason;
  /// The reason, then what the system says and what to do, one sentence a line.
  std::string explanation;
};

/// `error`: the open's errno (0 when it is not known); `what`: the error's own message, used
/// for the kinds this does not explain; `config_key`: the config key that names the device.
OpenDiagnosis diagnose_open_failure(const std::string& path, int error, const std::string& what,
                                    const std::string& config_key, const DeviceFacts& facts);

/// The pace of the attempts to open a device that fails, and of what is logged of them: the
/// first failure of a reason is told in full and tried again after 1 s, then 2, 5 and 10 s
/// (and every 10 s after), with a short line at most every 30 s; a new reason starts over.
class OpenRetryPacer {
 public:
  static constexpr std::array<double, 4> kDelaysS{1.0, 2.0, 5.0, 10.0};
  static constexpr double kStillEveryS = 30.0;

  enum class Log { kFull, kStill, kNothing };
  struct Step {
    Log log = Log::kFull;
    double retry_in_s = kDelaysS[0];
    std::size_t attempts = 1;    // with this reason, this one included
    double failing_for_s = 0.0;  // since the first attempt with this reason
  };
  /// An attempt at `now_s` failed with `reason`.
  Step failed(const std::string& reason, double now_s);

  struct Recovery {
    std::size_t attempts = 0;    // failed ones, every reason's
    double failing_for_s = 0.0;  // since the first of them
    std::string last_reason;
  };
  /// The device opened at `now_s`: what had failed before, if anything; the pace starts over.
  std::optional<Recovery> opened(double now_s);

 private:
  std::string reason_;
  std::size_t attempts_ = 0;  // with reason_
  double reason_since_s_ = 0.0;
  double logged_at_s_ = 0.0;
  std::size_t all_attempts_ = 0;
  double failing_since_s_ = 0.0;
};

}  // namespace braccio::gateway
