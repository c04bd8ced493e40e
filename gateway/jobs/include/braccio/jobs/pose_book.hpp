#pragma once
// Named poses (SavePose, ListPoses, DeletePose) for teach and replay: kept in the job store,
// so in the journal's file where there is one. Names are one word (is_one_word_name); at most
// kMaxPoses. A store that fails is a JOURNAL_FAULT for that request alone: poses never stop
// the jobs.

#include <optional>
#include <string>

#include "braccio/api.hpp"
#include "braccio/common/expected.hpp"
#include "braccio/jobs/job_store.hpp"
#include "braccio/model/arm_model.hpp"

namespace braccio::gateway {

class PoseBook {
 public:
  static constexpr std::size_t kMaxPoses = 1000;

  /// The store must outlive the book.
  explicit PoseBook(JobStore& store) : store_(store) {}

  /// `servo_deg` saved as `name` by `client`, replacing one of that name: the pose saved, or
  /// why not (a bad name, too many, the journal's fault).
  Expected<v1::Pose, v1::Error> save(const std::string& name, const model::ServoDegrees& servo_deg,
                                     const std::string& client);
  Expected<v1::PoseList, v1::Error> list() const;
  /// Nothing, or POSE_NOT_FOUND (or the journal's fault).
  std::optional<v1::Error> remove(const std::string& name);

 private:
  JobStore& store_;
};

}  // namespace braccio::gateway
