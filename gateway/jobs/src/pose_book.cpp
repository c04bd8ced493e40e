#include "braccio/jobs/pose_book.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>

#include "braccio/api/error.hpp"
#include "braccio/api/protocol.hpp"

namespace braccio::gateway {
namespace {

v1::Error journal_error(const std::string& what, const JournalError& e) {
  return make_error(v1::JOURNAL_FAULT, what + ": " + e.what());
}

}  // namespace

Expected<v1::Pose, v1::Error> PoseBook::save(const std::string& name,
                                             const model::ServoDegrees& servo_deg,
                                             const std::string& client) {
  if (!is_one_word_name(name))
    return unexpected(make_error(v1::INVALID_ARGUMENT,
                                 "'" + name.substr(0, 80) +
                                     "' is not a pose name: give 1..64 printable ASCII "
                                     "characters, no spaces",
                                 "save_pose.name"));
  v1::Pose pose;
  pose.set_name(name);
  for (double d : servo_deg) pose.add_servo_deg(d);
  pose.set_saved_by(client);
  pose.set_saved_unix_s(unix_now_s());
  try {
    const std::vector<v1::Pose> kept = store_.poses();
    const bool replaces =
        std::any_of(kept.begin(), kept.end(), [&](const v1::Pose& p) { return p.name() == name; });
    if (!replaces && kept.size() >= kMaxPoses)
      return unexpected(make_error(v1::INVALID_ARGUMENT,
                                   "there are " + std::to_string(kept.size()) +
                                       " saved poses, the most kept: delete one first",
                                   "save_pose.name"));
    store_.put_pose(pose);
  } catch (const JournalError& e) {
    return unexpected(journal_error("the pose '" + name + "' was not saved", e));
  }
  spdlog::info("pose '{}' saved by {}", name, client);
  return pose;
}

Expected<v1::PoseList, v1::Error> PoseBook::list() const {
  try {
    v1::PoseList out;
    for (v1::Pose& p : store_.poses()) *out.add_poses() = std::move(p);
    return out;
  } catch (const JournalError& e) {
    return unexpected(journal_error("the saved poses cannot be read", e));
  }
}

std::optional<v1::Error> PoseBook::remove(const std::string& name) {
  try {
    if (store_.delete_pose(name)) return std::nullopt;
  } catch (const JournalError& e) {
    return journal_error("the pose '" + name + "' was not deleted", e);
  }
  return make_error(v1::POSE_NOT_FOUND,
                    "no saved pose is named '" + name.substr(0, 80) + "' (ListPoses shows them)",
                    "delete_pose.name");
}

}  // namespace braccio::gateway
