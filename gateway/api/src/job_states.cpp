#include "braccio/api/job_states.hpp"

namespace braccio::gateway {

bool is_final(v1::JobState s) {
  return s == v1::JOB_STATE_SUCCEEDED || s == v1::JOB_STATE_FAILED ||
         s == v1::JOB_STATE_CANCELLED || s == v1::JOB_STATE_REJECTED ||
         s == v1::JOB_STATE_INTERRUPTED;
}

const char* to_string(v1::JobState state) {
  switch (state) {
    case v1::JOB_STATE_QUEUED:
      return "QUEUED";
    case v1::JOB_STATE_RUNNING:
      return "RUNNING";
    case v1::JOB_STATE_SUCCEEDED:
      return "SUCCEEDED";
    case v1::JOB_STATE_FAILED:
      return "FAILED";
    case v1::JOB_STATE_CANCELLED:
      return "CANCELLED";
    case v1::JOB_STATE_REJECTED:
      return "REJECTED";
    case v1::JOB_STATE_INTERRUPTED:
      return "INTERRUPTED";
    default:
      break;
  }
  return "UNSPECIFIED";
}

v1::JobKind kind_of(const v1::JobSpec& spec) {
  switch (spec.kind_case()) {
    case v1::JobSpec::kPickPlace:
      return v1::JOB_KIND_PICK_PLACE;
    case v1::JobSpec::kTrajectory:
      return v1::JOB_KIND_TRAJECTORY;
    case v1::JobSpec::kJointMove:
      return v1::JOB_KIND_JOINT_MOVE;
    case v1::JobSpec::kHome:
      return v1::JOB_KIND_HOME;
    case v1::JobSpec::kGripper:
      return v1::JOB_KIND_GRIPPER;
    case v1::JobSpec::KIND_NOT_SET:
      break;
  }
  return v1::JOB_KIND_UNSPECIFIED;
}

}  // namespace braccio::gateway
