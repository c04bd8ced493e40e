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
// Jobs run one at a time in submission order; the queue (the running job not counted, the
// submissions being planned counted) holds at most max_queue_depth. A job is planned when it is
// submitted (from where the jobs before it leave the arm), so an unreachable one is REJECTED
// before anything moves; submit() answers once that plan is made. A queued job keeps its
// request and where its plan ends, not its frames, and is planned again from the arm's actual
// command when it starts (unless it starts at once from where it was planned). Its whole
// motion is then pushed to the backend, and the backend's states (one per servo frame, given
// to on_state()) drive the progress, the phases, the supervision and the end of the job. The
// engine commands the backend (push, hold) and learns of it only through on_state().
//
// Planning runs on the engine's PlanWorker thread, never on the caller's, within
// max_planning_s: an e-stop, a cancel or a shutdown acts at once, abandons the planning in
// progress, and answers the submissions still being planned (REJECTED with the reason).
//
// Preflight (backend.capabilities().preflight: a Mega with `preflight: true`): every plan, at
// submission and again when a queued job is planned anew to start, is then run on the backend's
// twin copy of the cell (Backend::dry_run, see preflight() below) on the same PlanWorker thread
// and within the same max_planning_s. A failed dry run REJECTS the submission with
// PREFLIGHT_FAILED (nothing queued, nothing moved), or ends the starting job FAILED with it
// before any setpoint is pushed.
//
// Every fault goes the same road: the backend holds, the job ends FAILED (or CANCELLED) with
// its reason, the store records it and the event is pushed. A backend fault (healthy = false)
// also ends every queued job, and new jobs are refused while the backend reports it. The
// e-stop holds, ends the running job and every queued one, and refuses new jobs until reset.
//
// The store is written before anything is told: a job's record is put before its QUEUED reply
// and before each of its events, an e-stop and a reset are recorded before they return (so
// before the dispatcher acknowledges them). With the journal (SqliteJobStore) that makes
// every acknowledged fact durable.
//
// A journal that cannot be written (a full disk, a lock held too long) is a fault like the
// backend's, on the same road: the arm holds, the running job ends FAILED and the queued ones
// CANCELLED, JOURNAL_FAULT naming the journal's error, and new jobs are refused. What the
// journal could not take is still told: each such change goes to the clients (its event, GetJob,
// ListJobs) marked Job.not_journaled, and is kept here until the journal takes it. Every
// journal_retry_s the engine (from on_state) writes those again, then a probe; once both
// succeed it accepts jobs again, with no restart. Both changes are logged.
//
// Space (min_free_bytes, the store's space()): below it new jobs are refused (JOURNAL_FAULT,
// the free bytes and the key) while the jobs already accepted go on and their ends are written
// into the space kept; checked at each submission and every journal_retry_s.
// After a restart, recover_after_restart() ends what the journal says was unfinished without
// moving the arm: the running job INTERRUPTED, the queued ones CANCELLED, both with
// GATEWAY_RESTARTED; an e-stop engaged and not reset is engaged again.
//
// Client keys (SubmitJob.client_key): a submission whose key its client used for a job already
// accepted (or still being planned) answers that job (duplicate), with the same spec; with
// another spec it is REJECTED (INVALID_ARGUMENT, submit_job.client_key).
//
// Not thread-safe: it lives on the server's io thread; on_state() must be called there too, and
// `post` must run what it is given on that thread (the plans' results come back through it).

#include <chrono>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>

#include "braccio/api.hpp"
#include "braccio/backends/backend.hpp"
#include "braccio/common/expected.hpp"
#include "braccio/jobs/job_store.hpp"
#include "braccio/jobs/plan_worker.hpp"
#include "braccio/jobs/supervision.hpp"
#include "braccio/planning/planner.hpp"

namespace braccio::gateway {

/// The preflight of `plan` (made for `request` from `start`, with the object's yaw the planner
/// was given): backend.dry_run() with the plan's setpoints and, for a pick/place of a ball or a
/// box, that object resting on the table at the pick point (a box at the request's yaw, else at
/// `object_yaw_rad`, else square to the arm as the planner then grasps it); its states judged as
/// a live job on the twin is (Supervisor with every twin capability: the grasp from the lift to
/// the release) and by their health (a link on or under the table, a refused setpoint). The
/// failure is PREFLIGHT_FAILED, "preflight on the twin: <reason> (phase <name>, t = X.XX s)",
/// t from the plan's start; nothing when it went well or the backend has no preflight. Any
/// thread; moves nothing.
std::optional<JobFailure> preflight(const Backend& backend, const MotionRequest& request,
                                    const Plan& plan, const model::ServoDegrees& start,
                                    std::optional<double> object_yaw_rad);

class JobEngine {
 public:
  /// Called for every change of a job, with the session that submitted it.
  using EventCallback = std::function<void(const v1::Job& job, std::uint64_t owner_session)>;
  /// The answer to one submit(): QUEUED with the job's id, or REJECTED with the error.
  using SubmitDone = std::function<void(const v1::SubmitJobReply& reply)>;
  using Post = PlanWorker::Deliver;

  struct Options {
    std::uint32_t max_queue_depth = 16;  // queued jobs, the running one not counted
    double max_planning_s = 5.0;         // a plan taking longer is refused (LIMIT_EXCEEDED)
    // Below this many free bytes on the store's filesystem new jobs are refused (0: no check).
    std::uint64_t min_free_bytes = 0;
    // How often (wall seconds) a journal that failed is tried again and the space looked at.
    double journal_retry_s = 1.0;
    // A pick/place whose object ends farther from its place point (in the table's plane)
    // warns: limits.place_tolerance_mm.
    double place_tolerance_m = 0.005;
  };

  /// The journal as the engine sees it (Welcome, telemetry, braccio info).
  struct JournalStatus {
    bool accepting = true;            // false: new jobs refused, `fault` says why
    std::string fault;                // a write's error, or the space short; empty while accepting
    std::optional<StoreSpace> space;  // at the last look; none for a store in memory
    std::size_t unjournaled = 0;      // jobs whose last change the journal lacks
  };

  /// The planner, backend and store must outlive the engine.
  JobEngine(const Planner& planner, Backend& backend, JobStore& store, Options options,
            EventCallback on_event, Post post);
  ~JobEngine();
  JobEngine(const JobEngine&) = delete;
  JobEngine& operator=(const JobEngine&) = delete;

  /// `done` is called once, on the engine's thread: at once for a request refused before
  /// planning, else when its plan is made (or the planning abandoned by an e-stop or shutdown).
  void submit(const v1::JobSpec& spec, const std::string& client, std::uint64_t session,
              SubmitDone done, const std::string& client_key = {});
  static constexpr std::size_t kMaxClientKeyBytes = 128;

  /// Call once, before the first request: ends the jobs the store holds unfinished (a gateway
  /// that stopped without ending them), announcing each to on_event (owner session 0), and
  /// engages the e-stop again if the store's last e-stop event engaged it. Moves nothing.
  /// Returns how many jobs it ended.
  std::size_t recover_after_restart();
  Expected<v1::Job, v1::Error> cancel(std::uint64_t job_id, const std::string& client);
  Expected<v1::Job, v1::Error> get(std::uint64_t job_id) const;
  v1::JobList list(const v1::ListJobs& request) const;
  /// The servo angles the arm is commanded to, at the last servo frame.
  const model::ServoDegrees& commanded() const { return latest_.commanded; }

  void estop(const std::string& reason, const std::string& client);
  void reset_estop(const std::string& client);
  bool estopped() const { return estop_; }

  /// Holds the arm and ends every job with SHUTTING_DOWN; refuses new ones from then on.
  void shutdown(const std::string& reason);

  /// One backend servo frame.
  void on_state(const BackendState& state);

  const v1::Job* running() const;
  /// Queued jobs, the one being planned to start included.
  std::size_t queued() const { return queue_.size() + (starting_ ? 1 : 0); }
  /// True while a submission or a start is being planned.
  bool planning() const { return !submissions_.empty() || starting_.has_value(); }

  JournalStatus journal_status() const;
  const Options& options() const { return options_; }

 private:
  struct Active {
    JobRecord record;
    MotionRequest request;
    std::optional<Plan> plan;  // frames only while it is about to start
    model::ServoDegrees planned_from{};
    std::uint64_t session = 0;
    std::uint64_t first_seq = 0;
    std::uint64_t last_seq = 0;
    std::uint64_t executed_seq = 0;  // the newest setpoint reported played: never goes back
    Supervisor::Watch watch;
  };
  struct Submission {
    v1::JobSpec spec;
    MotionRequest request;
    std::string client;
    std::uint64_t session = 0;
    SubmitDone done;
    model::ServoDegrees planned_from{};  // set when its planning starts
    std::string client_key;
    std::vector<SubmitDone> retries;  // the same key and spec, sent again while it is planned
  };
  struct Starting {
    std::uint64_t job_id = 0;
    PlanWorker::Ticket ticket = 0;
  };

  void emit(Active& a);
  /// Writes to the store; a journal that fails is a fault (held, reported), never a throw, and
  /// the record is kept in unjournaled_ until the store takes it.
  bool store_put(const JobRecord& record);
  void journal_failed(const std::string& why);
  /// Every journal_retry_s: the space looked at; a failed journal written again (what it lacks,
  /// then a probe) and, once it takes them, jobs accepted again.
  void check_journal(bool now = false);
  /// Why new jobs are refused for the journal's sake (fault or space); nothing if they are not.
  std::optional<std::string> journal_refusal();
  /// An answer to a SubmitJob whose client key names `original`, or a refusal if the spec differs.
  v1::SubmitJobReply answer_retry(const JobRecord& original, const v1::JobSpec& spec) const;
  /// A plan's result, with its preflight's failure if it had one.
  using OnPlanned = void (JobEngine::*)(PlanWorker::Ticket, PlanWorker::Result,
                                        std::optional<JobFailure>);
  PlanWorker::Ticket plan_async(const MotionRequest& request, const model::ServoDegrees& start,
                                OnPlanned on_planned);
  void plan_next_submission();
  void on_submission_planned(PlanWorker::Ticket ticket, PlanWorker::Result plan,
                             std::optional<JobFailure> preflight_failure);
  void reject_submissions(const v1::Error& error);
  void start_next();
  void on_start_planned(PlanWorker::Ticket ticket, PlanWorker::Result plan,
                        std::optional<JobFailure> preflight_failure);
  void run(std::uint64_t id);
  /// Ends the running job, the one starting and every queued one (e-stop, shutdown, fault).
  void end_all(v1::ErrorCode code, const std::string& why, const std::string& not_started_prefix);
  /// Ends an active job (recorded, announced) and returns its final record.
  v1::Job finish(std::uint64_t id, v1::JobState state, v1::ErrorCode code,
                 const std::string& message);
  void fail_running(const JobFailure& failure);
  /// A succeeded pick/place's placement: its error on the job, a warning past the tolerance.
  void judge_placement(v1::Job& job, const Placement& placed,
                       const Eigen::Vector3d& p_place_m) const;
  void set_plan(Active& a, Plan plan);

  Backend& backend_;
  JobStore& store_;
  Options options_;
  EventCallback on_event_;
  Supervisor supervisor_;
  std::map<std::uint64_t, Active> active_;  // queued, starting and running
  std::deque<std::uint64_t> queue_;
  std::optional<Starting> starting_;  // popped from the queue, planned again to start
  std::optional<std::uint64_t> running_;
  std::deque<Submission> submissions_;  // the front one is being planned
  std::optional<PlanWorker::Ticket> submission_ticket_;
  std::uint64_t next_seq_ = 1;
  bool estop_ = false;
  bool shutting_down_ = false;
  bool in_start_next_ = false;
  std::string journal_fault_;  // why the store could not be written (empty: it can)
  std::string space_short_;    // why the space is short of min_free_bytes (empty: it is not)
  std::optional<StoreSpace> space_;
  // The last record of each job the store could not take (marked not_journaled): what GetJob
  // and ListJobs answer for it until the store takes it.
  std::map<std::uint64_t, JobRecord> unjournaled_;
  std::chrono::steady_clock::time_point next_journal_check_{};
  BackendState latest_;
  std::shared_ptr<bool> alive_ = std::make_shared<bool>(true);  // for the posted plan results
  PlanWorker worker_;  // last: joined before everything above goes
};

}  // namespace braccio::gateway
