#pragma once
// The jobs room: the jobs on the one arm, from submission to their end.
//
// Owns: the job engine (queue, lifecycle, cancel, e-stop; this file), the JobStore seam where
// records and ids live (job_store.hpp), supervision by what the backend measures
// (supervision.hpp), and the mapping of the wire's JobSpec into the planner's requests
// (job_spec_mapping.hpp). May call: planning, the Backend contract, the api room's messages.
//
// JobEngine:
//
//   submit -> QUEUED -> RUNNING (phase, progress) -> SUCCEEDED | FAILED (reason) | CANCELLED
//
// Jobs run one at a time in submission order; the queue (the running job not counted) holds at
// most max_queue_depth. A job is planned when it is submitted (from where the jobs before it
// leave the arm), so an unreachable one is REJECTED before anything moves, and planned again
// from the arm's actual command when it starts. Its whole motion is then pushed to the
// backend, and the backend's states (one per servo frame, given to on_state()) drive the
// progress, the phases, the supervision and the end of the job. The engine commands the
// backend (push, hold) and learns of it only through on_state().
//
// Every fault goes the same road: the backend holds, the job ends FAILED (or CANCELLED) with
// its reason, the store records it and the event is pushed. A backend fault (healthy = false)
// also ends every queued job, and new jobs are refused while the backend reports it. The
// e-stop holds, ends the running job and every queued one, and refuses new jobs until reset.
//
// Not thread-safe: it lives on the server's io thread; on_state() must be called there too.

#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <optional>
#include <string>

#include "braccio/api.hpp"
#include "braccio/backends/backend.hpp"
#include "braccio/common/expected.hpp"
#include "braccio/jobs/job_store.hpp"
#include "braccio/jobs/supervision.hpp"
#include "braccio/planning/planner.hpp"

namespace braccio::gateway {

class JobEngine {
 public:
  /// Called for every change of a job, with the session that submitted it.
  using EventCallback = std::function<void(const v1::Job& job, std::uint64_t owner_session)>;

  struct Options {
    std::uint32_t max_queue_depth = 16;  // queued jobs, the running one not counted
  };

  /// The planner, backend and store must outlive the engine.
  JobEngine(const Planner& planner, Backend& backend, JobStore& store, Options options,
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

  /// One backend servo frame.
  void on_state(const BackendState& state);

  const v1::Job* running() const;
  std::size_t queued() const { return queue_.size(); }

 private:
  struct Active {
    JobRecord record;
    MotionRequest request;
    std::optional<Plan> plan;
    std::uint64_t session = 0;
    std::uint64_t first_seq = 0;
    std::uint64_t last_seq = 0;
    Supervisor::Watch watch;
  };

  void emit(const Active& a);
  void start_next();
  /// Ends an active job (recorded, announced) and returns its final record.
  v1::Job finish(std::uint64_t id, v1::JobState state, v1::ErrorCode code,
                 const std::string& message);
  void fail_running(const JobFailure& failure);
  void set_plan(Active& a, Plan plan);
  Expected<Plan, PlanError> plan_for(const Active& a, const model::ServoDegrees& start) const;

  const Planner& planner_;
  Backend& backend_;
  JobStore& store_;
  Options options_;
  EventCallback on_event_;
  Supervisor supervisor_;
  std::map<std::uint64_t, Active> active_;  // queued and running
  std::deque<std::uint64_t> queue_;
  std::optional<std::uint64_t> running_;
  std::uint64_t next_seq_ = 1;
  bool estop_ = false;
  bool shutting_down_ = false;
  bool starting_ = false;
  BackendState latest_;
};

}  // namespace braccio::gateway
