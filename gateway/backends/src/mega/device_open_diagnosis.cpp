#include "braccio/backends/mega/device_open_diagnosis.hpp"

#include <algorithm>
#include <cerrno>

namespace braccio::gateway {
namespace {

std::string joined(const std::vector<std::string>& items) {
  std::string out;
  for (const std::string& item : items) out += (out.empty() ? "" : ", ") + item;
  return out;
}

std::string holder_text(const DeviceHolder& holder) {
  return "pid " + std::to_string(holder.pid) + " (" + holder.command_line + ")";
}

OpenDiagnosis no_such_device(const std::string& path, const std::string& config_key,
                             const DeviceFacts& facts) {
  const std::vector<std::string> present = facts.serial_devices();
  OpenDiagnosis d{OpenFailure::kNoSuchDevice, "cannot open " + path + ": no such device", {}};
  d.reason +=
      present.empty() ? " (no serial device present)" : " (present: " + joined(present) + ")";
  d.explanation = d.reason + "\n  ";
  d.explanation +=
      present.empty()
          ? "No serial device is present (/dev/ttyACM*, /dev/ttyUSB*, /dev/braccio, "
            "/dev/serial/by-id/*): check that the board is plugged in and powered, and that its "
            "USB cable carries data (some carry only power)."
          : "Serial devices present: " + joined(present) +
                ". If one of them is the Mega, name it in the config; else check that the board "
                "is plugged in and that its USB cable carries data (some carry only power).";
  d.explanation += "\n  A Mega appears as /dev/ttyACM*, a clone with a CH340 as /dev/ttyUSB*; " +
                   config_key + " names the device (--set " + config_key + "=PATH for one run).";
  return d;
}

OpenDiagnosis permission_denied(const std::string& path, const DeviceFacts& facts) {
  const std::optional<DeviceAccess> access = facts.access_of(path);
  OpenDiagnosis d{
      OpenFailure::kPermissionDenied, "cannot open " + path + ": permission denied", {}};
  if (!access) {
    d.explanation = d.reason + "\n  Its group cannot be read (ls -l " + path +
                    "); the gateway's user is not allowed to open it: add the user to the "
                    "device's group (usually dialout) or give it the device with a udev rule.";
    return d;
  }
  const std::string& user = access->user;
  const std::string& group = access->group;
  d.reason += " (group " + group + "; user " + user +
              (access->process_in_group ? " is in it)" : " is not in it)");
  d.explanation = d.reason + "\n  The gateway runs as " + user + ", who may not open " + path +
                  ": it belongs to group " + group + ".";
  if (access->process_in_group) {
    d.explanation += "\n  This process is in group " + group +
                     ", yet the device refuses it: check its mode (ls -l " + path +
                     ", group read and write are needed), or give it to " + user +
                     " with a udev rule.";
  } else if (access->user_listed_in_group) {
    d.explanation += "\n  " + user + " is listed in group " + group +
                     " but this process is not: log in again (or restart the service) so that "
                     "the new group applies.";
  } else {
    d.explanation += "\n  Fix: sudo usermod -aG " + group + " " + user +
                     ", then a new login (the group applies to processes started after it).";
  }
  d.explanation +=
      "\n  Or a udev rule, e.g. /etc/udev/rules.d/99-braccio.rules: SUBSYSTEM==\"tty\", "
      "ATTRS{idVendor}==\"2341\", GROUP=\"" +
      group + "\", MODE=\"0660\", SYMLINK+=\"braccio\" (then sudo udevadm trigger).";
  return d;
}

OpenDiagnosis busy(const std::string& path, const DeviceFacts& facts) {
  const std::vector<DeviceHolder> holders = facts.holders_of(path);
  OpenDiagnosis d{OpenFailure::kBusy, "cannot open " + path + ": busy", {}};
  if (holders.empty()) {
    d.reason += " (no process found holding it)";
    d.explanation = d.reason + "\n  Another process holds " + path +
                    " (or locked it for itself), but none this one may see has it open: look "
                    "with sudo fuser -v " +
                    path + " or sudo lsof " + path + ".";
  } else {
    std::vector<std::string> named;
    for (const DeviceHolder& holder : holders) named.push_back(holder_text(holder));
    d.reason += ", held by " + joined(named);
    d.explanation = d.reason + "\n  Another process holds " + path + ": " + joined(named) + ".";
  }
  d.explanation +=
      "\n  Stop it (another gateway, a serial monitor such as the Arduino IDE's, minicom, "
      "screen, ModemManager) and the gateway opens the device at its next try.";
  return d;
}

}  // namespace

OpenDiagnosis diagnose_open_failure(const std::string& path, int error, const std::string& what,
                                    const std::string& config_key, const DeviceFacts& facts) {
  switch (error) {
    case ENOENT:
    case ENODEV:
    case ENXIO:
      return no_such_device(path, config_key, facts);
    case EACCES:
    case EPERM:
      return permission_denied(path, facts);
    case EBUSY:
      return busy(path, facts);
    default: {
      OpenDiagnosis d{OpenFailure::kOther, "cannot open " + path + ": " + what, {}};
      d.explanation = d.reason;
      return d;
    }
  }
}

OpenRetryPacer::Step OpenRetryPacer::failed(const std::string& reason, double now_s) {
  if (all_attempts_++ == 0) failing_since_s_ = now_s;
  Step step;
  if (attempts_ == 0 || reason != reason_) {
    reason_ = reason;
    attempts_ = 1;
    reason_since_s_ = logged_at_s_ = now_s;
    step.log = Log::kFull;
  } else {
    ++attempts_;
    step.log = Log::kNothing;
    if (now_s - logged_at_s_ >= kStillEveryS) {
      step.log = Log::kStill;
      logged_at_s_ = now_s;
    }
  }
  step.attempts = attempts_;
  step.failing_for_s = now_s - reason_since_s_;
  step.retry_in_s = kDelaysS[std::min(attempts_ - 1, kDelaysS.size() - 1)];
  return step;
}

std::optional<OpenRetryPacer::Recovery> OpenRetryPacer::opened(double now_s) {
  std::optional<Recovery> recovery;
  if (all_attempts_ > 0) recovery = Recovery{all_attempts_, now_s - failing_since_s_, reason_};
  *this = OpenRetryPacer();
  return recovery;
}

}  // namespace braccio::gateway
