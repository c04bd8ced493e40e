#pragma once
// JobEngine: the queue and lifecycle of jobs on the one arm.
//
//   submit -> QUEUED -> RUNNING (phase, progress) -> SUCCEEDED | FAILED (reason) | CANCELLED
//
// Jobs run one at a time in submission order; the queue (the running job not counted) holds at
// most max_queue_depth. A job is planned when it is submitted (from where the jobs before it
// leave the arm), so an unreachable one is REJECTED before anything moves, and planned again
// from the arm's actual command when it starts. Its whole motion is then streamed to the
// backend, and the backend's state (one per servo frame) drives the progress, the phases, the
// grasp checks of a pick/place and the end of the job.
//
// Every fault goes the same road: the backend holds, the job ends FAILED (or CANCELLED) with
// its reason, and the event is pushed. The e-stop holds, ends the running job and every queued
// one, and refuses new jobs until reset.
//
// Not thread-safe: it lives on the server's io thread; on_state() must be called there too.

#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <optional>
#include <string>

#include "braccio/api.hpp"
#include "braccio/gateway/backend.hpp"
#include "braccio/gateway/config.hpp"
#include "braccio/gateway/planner.hpp"

namespace braccio::gateway {

class JobEngine {
 public:
  /// Called for every change of a job, with the session that submitted it.
  using EventCallback = std::function<void(const v1::Job& job, std::uint64_t owner_session)>;

  JobEngine(const Planner& planner, Backend& backend, const LimitsConfig& limits,
            EventCallback on_event);

  v1::SubmitJobReply submit(const v1::JobSpec& spec, const std::string& client,
                            std::uint64_t session);
  Expected<v1::Job, v1::Error> cancel(std::uint64_t job_id, const std::string& client);
  Expected<v1::Job, v1::Error> get(std::uint64_t job_id) const;
  v1::JobList list(const v1::ListJobs& request) const;

  void estop(const std::string& reason, const std::string& client);
  void reset_estop(const std::string& client);
  bool estopped() const { return estop_; }

  /// Holds the arm and ends every job with SHUTTING_DOWN; refuses new ones from then on.
  void shutdown(const std::string& reason);

  /// One backend frame.
  void on_state(const BackendState& state);

  const v1::Job* running() const;
  std::size_t queued() const { return queue_.size(); }

 private:
  struct Record {
    v1::Job job;
    v1::JobSpec spec;
    std::optional<Plan> plan;
    std::uint64_t session = 0;
    std::uint64_t first_seq = 0;
    std::uint64_t last_seq = 0;
    std::string watched;    // the object held since the lift
    int settle_frames = 0;  // frames since the last setpoint was played
  };

  void emit(const Record& r);
  void start_next();
  void finish(Record& r, v1::JobState state, v1::ErrorCode code, const std::string& message);
  void trim_history();
  std::optional<double> object_yaw_near(const v1::JobSpec& spec) const;
  Record* running_record();

  const Planner& planner_;
  Backend& backend_;
  LimitsConfig limits_;
  EventCallback on_event_;
  BackendCapabilities caps_;
  std::map<std::uint64_t, Record> jobs_;
  std::deque<std::uint64_t> queue_;
  std::optional<std::uint64_t> running_;
  std::deque<std::uint64_t> finished_;
  std::uint64_t next_job_id_ = 1;
  std::uint64_t next_seq_ = 1;
  bool estop_ = false;
  bool shutting_down_ = false;
  bool starting_ = false;
  BackendState latest_;
};

v1::JobKind kind_of(const v1::JobSpec& spec);
const char* to_string(v1::JobState state);

}  // namespace braccio::gateway
