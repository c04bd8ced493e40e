// The real system's DeviceFacts (device_open_diagnosis.hpp): what /dev holds, the device's group
// and this process's (stat, getgroups, the group database), and /proc/*/fd for its holders.

#include <grp.h>
#include <pwd.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iterator>

#include "braccio/backends/mega/device_open_diagnosis.hpp"

namespace braccio::gateway {
namespace {

namespace fs = std::filesystem;

bool is_serial_name(const std::string& name) {
  return name.rfind("ttyACM", 0) == 0 || name.rfind("ttyUSB", 0) == 0 || name == "braccio";
}

std::string group_name(gid_t gid) {
  std::vector<char> buffer(16384);
  group entry{};
  group* found = nullptr;
  if (getgrgid_r(gid, &entry, buffer.data(), buffer.size(), &found) == 0 && found)
    return found->gr_name;
  return std::to_string(gid);
}

std::string read_command_line(const fs::path& process) {
  std::ifstream in(process / "cmdline", std::ios::binary);
  std::string line((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  while (!line.empty() && line.back() == '\0') line.pop_back();
  std::replace(line.begin(), line.end(), '\0', ' ');
  if (!line.empty()) return line;
  std::ifstream comm(process / "comm");
  std::string name;
  std::getline(comm, name);
  return "[" + name + "]";
}

class SystemDeviceFacts final : public DeviceFacts {
 public:
  std::vector<std::string> serial_devices() const override {
    std::vector<std::string> found;
    std::error_code ec;
    for (fs::directory_iterator it("/dev", ec), end; !ec && it != end; it.increment(ec)) {
      if (is_serial_name(it->path().filename().string())) found.push_back(it->path().string());
    }
    for (fs::directory_iterator it("/dev/serial/by-id", ec), end; !ec && it != end;
         it.increment(ec)) {
      found.push_back(it->path().string());
    }
    std::sort(found.begin(), found.end());
    return found;
  }

  std::optional<DeviceAccess> access_of(const std::string& path) const override {
    struct stat device {};
    if (::stat(path.c_str(), &device) != 0) return std::nullopt;
    DeviceAccess access;
    access.group = group_name(device.st_gid);
    const uid_t uid = geteuid();
    std::vector<char> buffer(16384);
    passwd entry{};
    passwd* found = nullptr;
    const bool known = getpwuid_r(uid, &entry, buffer.data(), buffer.size(), &found) == 0 && found;
    access.user = known ? std::string(found->pw_name) : std::to_string(uid);

    std::vector<gid_t> groups(static_cast<std::size_t>(std::max(getgroups(0, nullptr), 0)));
    const int count = getgroups(static_cast<int>(groups.size()), groups.data());
    groups.resize(static_cast<std::size_t>(std::max(count, 0)));
    groups.push_back(getegid());
    access.process_in_group =
        std::find(groups.begin(), groups.end(), device.st_gid) != groups.end();

    if (known) {
      int listed_count = 64;
      std::vector<gid_t> listed(static_cast<std::size_t>(listed_count));
      if (getgrouplist(found->pw_name, found->pw_gid, listed.data(), &listed_count) < 0) {
        listed.resize(static_cast<std::size_t>(listed_count));
        getgrouplist(found->pw_name, found->pw_gid, listed.data(), &listed_count);
      }
      listed.resize(static_cast<std::size_t>(std::max(listed_count, 0)));
      access.user_listed_in_group =
          std::find(listed.begin(), listed.end(), device.st_gid) != listed.end();
    }
    return access;
  }

  std::vector<DeviceHolder> holders_of(const std::string& path) const override {
    std::error_code ec;
    const fs::path target = fs::weakly_canonical(path, ec);  // a by-id link's tty
    std::vector<DeviceHolder> holders;
    for (fs::directory_iterator it("/proc", ec), end; !ec && it != end; it.increment(ec)) {
      const std::string name = it->path().filename().string();
      if (name.empty() ||
          !std::all_of(name.begin(), name.end(), [](char c) { return c >= '0' && c <= '9'; }))
        continue;
      std::error_code fd_ec;  // another user's fds are not ours to read: skipped
      for (fs::directory_iterator fd(it->path() / "fd", fd_ec), fd_end; !fd_ec && fd != fd_end;
           fd.increment(fd_ec)) {
        std::error_code link_ec;
        const fs::path open_file = fs::read_symlink(fd->path(), link_ec);
        if (link_ec || (open_file != target && open_file != fs::path(path))) continue;
        holders.push_back({std::stoi(name), read_command_line(it->path())});
        break;
      }
    }
    std::sort(holders.begin(), holders.end(),
              [](const DeviceHolder& a, const DeviceHolder& b) { return a.pid < b.pid; });
    return holders;
  }
};

}  // namespace

const DeviceFacts& system_device_facts() {
  static const SystemDeviceFacts facts;
  return facts;
}

}  // namespace braccio::gateway
