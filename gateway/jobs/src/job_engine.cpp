#include "braccio/jobs/job_engine.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "braccio/api/error.hpp"
#include "braccio/api/job_states.hpp"
#include "braccio/jobs/job_spec_mapping.hpp"

namespace braccio::gateway {
namespace {

Unexpected<v1::Error> not_found(std::uint64_t job_id) {
  return unexpected(make_error(
      v1::JOB_NOT_FOUND, "no job " + std::to_string(job_id) + " (ListJobs shows the known ones)",
      "job_id"));
}

// Where the backend saw each object, as the journal keeps it (the telemetry's mapping, which
// lives in the server room; the grasp state's is one for both, job_spec_mapping.hpp).
std::vector<v1::ObjectTelemetry> objects_of(const BackendState& s) {
  std::vector<v1::ObjectTelemetry> out;
  for (const ObjectReport& o : s.objects) {
    v1::ObjectTelemetry& t = out.emplace_back();
    t.set_name(o.name);
    const Eigen::Vector3d p = o.X_WO.translation() * 1e3;
    const Eigen::Quaterniond q(o.X_WO.rotation());
    v1::PoseMm* pose = t.mutable_pose();
    pose->set_x_mm(p.x());
    pose->set_y_mm(p.y());
    pose->set_z_mm(p.z());
    pose->set_qw(q.w());
    pose->set_qx(q.x());
    pose->set_qy(q.y());
    pose->set_qz(q.z());
    t.set_grasp(to_proto(o.grasp));
    t.set_predicted(o.predicted);  // a shadow twin's, kept as what it is
  }
  return out;
}

// The submission's answer, and its retries' (the same key and spec sent while it was planned).
template <class Submission>
void answer(Submission& sub, const v1::SubmitJobReply& reply) {
  sub.done(reply);
  for (auto& retry : sub.retries) {
    v1::SubmitJobReply again = reply;
    again.set_duplicate(reply.state() != v1::JOB_STATE_REJECTED);
    retry(again);
  }
}

bool same_spec(const v1::JobSpec& a, const v1::JobSpec& b) {
  return a.SerializeAsString() == b.SerializeAsString();
}

constexpr int kPreflightSettleFrames = 5;

}  // namespace

std::optional<JobFailure> preflight(const Backend& backend, const MotionRequest& request,
                                    const Plan& plan, const model::ServoDegrees& start,
                                    std::optional<double> object_yaw_rad) {
  if (plan.frames.empty()) return {};
  DryRunRequest dry;
  dry.start = start;
  // The servos are at their last setpoint within a frame or two (planned within their speed);
  // what follows is the arm at rest. A fifth of the live twin's half second of settling.
  dry.settle_frames = kPreflightSettleFrames;
  dry.setpoints.reserve(plan.frames.size());
  std::uint64_t seq = 1;
  for (const model::ServoDegrees& f : plan.frames) dry.setpoints.push_back({seq++, f});
  if (const auto* pp = std::get_if<PickPlaceRequest>(&request);
      pp && (pp->object == ObjectKind::kBall || pp->object == ObjectKind::kBox)) {
    SceneObject o;
    o.name = to_string(pp->object);
    o.shape =
        pp->object == ObjectKind::kBox ? SceneObject::Shape::kBox : SceneObject::Shape::kSphere;
    const Eigen::Vector3d& p = pp->p_pick_m;
    const double yaw = pp->object_yaw_rad ? *pp->object_yaw_rad
                       : object_yaw_rad   ? *object_yaw_rad
                                          : std::atan2(p.y(), p.x());  // square to the arm
    o.X_WO =
        Eigen::Translation3d(p.x(), p.y(), 0.0) * Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ());
    dry.objects.push_back(std::move(o));
  }
  const std::optional<std::vector<BackendState>> states = backend.dry_run(dry);
  if (!states) return {};
  // Judged as a live job on the twin is: every grasp check the twin's capabilities allow.
  const Supervisor judge(BackendCapabilities{
      .measured_joints = true, .object_poses = true, .grasp_state = true, .gripper_pose = true});
  Supervisor::Watch watch;
  const int n = static_cast<int>(plan.frames.size());
  for (std::size_t k = 0; k < states->size(); ++k) {
    const BackendState& s = (*states)[k];
    const int index = std::min(static_cast<int>(k), n - 1);
    std::optional<JobFailure> failure;
    if (!s.healthy) {
      failure = JobFailure{v1::PREFLIGHT_FAILED, s.fault};
    } else if (!s.refusal.empty()) {
      failure = JobFailure{v1::PREFLIGHT_FAILED, "the twin refused a setpoint: " + s.refusal};
    } else if (static_cast<int>(k) < n) {
      failure = judge.check_grasp(plan, index, s, watch);
    }
    if (!failure) continue;
    char when[64];
    std::snprintf(when, sizeof when, ", t = %.2f s)",
                  static_cast<double>(k + 1) * plan.servo_frame_s);
    return JobFailure{v1::PREFLIGHT_FAILED, "preflight on the twin: " + failure->message +
                                                " (phase " +
                                                plan.phases[plan.phase_at(index)].name + when};
  }
  return {};
}

JobEngine::JobEngine(const Planner& planner, Backend& backend, JobStore& store, Options options,
                     EventCallback on_event, Post post)
    : backend_(backend),
      store_(store),
      options_(options),
      on_event_(std::move(on_event)),
      supervisor_(backend.capabilities()),
      latest_(backend.latest()),
      worker_(planner, options.max_planning_s, std::move(post)) {
  check_journal(/*now=*/true);  // the space, for the first Welcome
}

JobEngine::~JobEngine() { *alive_ = false; }

void JobEngine::emit(Active& a) {
  // Announced even when the journal failed, marked: the clients must learn of the fault it
  // causes, and that the journal lacks it.
  a.record.job.set_not_journaled(false);
  const bool on_record = store_put(a.record);
  a.record.job.set_not_journaled(!on_record);
  if (on_event_) on_event_(a.record.job, a.session);
}

bool JobEngine::store_put(const JobRecord& record) {
  const std::uint64_t id = record.job.job_id();
  try {
    store_.put(record);
    unjournaled_.erase(id);
    return true;
  } catch (const JournalError& e) {
    journal_failed(e.what());
    JobRecord& kept = unjournaled_[id] = record;
    kept.job.set_not_journaled(true);
    return false;
  }
}

namespace {
std::string every(double s) {
  char text[48];
  std::snprintf(text, sizeof text, "every %.3g s", s);
  return text;
}
std::string kib(std::uint64_t bytes) {
  char text[64];
  std::snprintf(text, sizeof text, "%llu bytes (%.1f KiB)", static_cast<unsigned long long>(bytes),
                static_cast<double>(bytes) / 1024.0);
  return text;
}
}  // namespace

void JobEngine::journal_failed(const std::string& why) {
  backend_.hold();
  if (journal_fault_.empty()) {
    spdlog::error(
        "{}: the arm holds, the jobs end and no job is accepted until it can be written again "
        "(tried {})",
        why, every(options_.journal_retry_s));
    next_journal_check_ = std::chrono::steady_clock::now() +
                          std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                              std::chrono::duration<double>(options_.journal_retry_s));
  }
  journal_fault_ = why;
}

void JobEngine::check_journal(bool now) {
  const auto t = std::chrono::steady_clock::now();
  if (!now && t < next_journal_check_) return;
  next_journal_check_ = t + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                std::chrono::duration<double>(options_.journal_retry_s));
  try {
    space_ = store_.space();
  } catch (const std::exception& e) {
    spdlog::debug("journal space: {}", e.what());
  }
  std::string short_now;
  if (space_ && options_.min_free_bytes > 0 && space_->free_bytes < options_.min_free_bytes) {
    short_now = "the job journal's filesystem has " + kib(space_->free_bytes) +
                " free, under journal.min_free_bytes (" + kib(options_.min_free_bytes) +
                "): free space there (or lower the key)";
  }
  if (short_now.empty() != space_short_.empty()) {
    if (short_now.empty()) {
      spdlog::info("the job journal's filesystem has {} free again (journal.min_free_bytes {}){}",
                   kib(space_->free_bytes), kib(options_.min_free_bytes),
                   journal_fault_.empty() ? ": jobs are accepted again" : "");
    } else {
      spdlog::warn("{}; new jobs are refused meanwhile, the jobs accepted go on and end on record",
                   short_now);
    }
  }
  space_short_ = std::move(short_now);
  if (journal_fault_.empty() && unjournaled_.empty()) return;
  // What the clients were told and the journal lacks, oldest first, then a probe: a journal
  // that takes both is written again.
  std::size_t written = 0;
  try {
    while (!unjournaled_.empty()) {
      JobRecord r = unjournaled_.begin()->second;
      r.job.set_not_journaled(false);
      store_.put(r);
      unjournaled_.erase(unjournaled_.begin());
      ++written;
    }
    store_.probe();
  } catch (const JournalError& e) {
    if (journal_fault_.empty()) journal_failed(e.what());
    journal_fault_ = e.what();
    return;
  }
  if (!journal_fault_.empty()) {
    spdlog::info(
        "the job journal can be written again ({} job change(s) it lacked now recorded): jobs are "
        "accepted again",
        written);
    journal_fault_.clear();
  }
}

std::optional<std::string> JobEngine::journal_refusal() {
  if (!journal_fault_.empty()) {
    return "the job journal cannot be written (" + journal_fault_ +
           "): the arm holds and no job is accepted until it can be; the gateway tries it " +
           every(options_.journal_retry_s);
  }
  check_journal(/*now=*/true);
  if (!space_short_.empty()) return space_short_ + ": no new job is accepted until there is";
  return std::nullopt;
}

JobEngine::JournalStatus JobEngine::journal_status() const {
  JournalStatus s;
  s.space = space_;
  s.unjournaled = unjournaled_.size();
  if (!journal_fault_.empty()) {
    s.accepting = false;
    s.fault = "the job journal cannot be written: " + journal_fault_;
  } else if (!space_short_.empty()) {
    s.accepting = false;
    s.fault = space_short_;
  }
  return s;
}

v1::SubmitJobReply JobEngine::answer_retry(const JobRecord& original,
                                           const v1::JobSpec& spec) const {
  v1::SubmitJobReply reply;
  const std::uint64_t id = original.job.job_id();
  v1::JobSpec unlabelled = spec;
  unlabelled.clear_label();
  if (!same_spec(unlabelled, original.spec) || spec.label() != original.job.label()) {
    reply.set_state(v1::JOB_STATE_REJECTED);
    *reply.mutable_error() = make_error(
        v1::INVALID_ARGUMENT,
        "submit_job.client_key '" + original.client_key + "' was used for job " +
            std::to_string(id) +
            " with another spec: a retry must send the same spec; a new job needs a new key",
        "submit_job.client_key");
    return reply;
  }
  auto it = active_.find(id);
  auto kept = unjournaled_.find(id);
  reply.set_job_id(id);
  reply.set_state(it != active_.end()          ? it->second.record.job.state()
                  : kept != unjournaled_.end() ? kept->second.job.state()
                                               : original.job.state());
  reply.set_duplicate(true);
  return reply;
}

const v1::Job* JobEngine::running() const {
  if (!running_) return nullptr;
  auto it = active_.find(*running_);
  return it == active_.end() ? nullptr : &it->second.record.job;
}

void JobEngine::set_plan(Active& a, Plan plan) {
  v1::Job& job = a.record.job;
  a.plan = std::move(plan);
  job.clear_phases();
  for (const PlanPhase& p : a.plan->phases) job.add_phases(p.name);
  job.clear_warnings();
  for (const std::string& w : a.plan->warnings) job.add_warnings(w);
  job.set_phase_count(static_cast<std::uint32_t>(a.plan->phases.size()));
  job.set_planned_duration_s(a.plan->duration_s());
}

PlanWorker::Ticket JobEngine::plan_async(const MotionRequest& request,
                                         const model::ServoDegrees& start, OnPlanned on_planned) {
  const std::optional<double> yaw = supervisor_.object_yaw_near(request, latest_);
  // Written on the worker's thread before the result is posted, read on ours after it.
  auto failure = std::make_shared<std::optional<JobFailure>>();
  PlanWorker::AfterPlan after_plan;
  if (supervisor_.capabilities().preflight) {
    after_plan = [&backend = backend_, request, start, yaw, failure](const Plan& plan) {
      *failure = preflight(backend, request, plan, start, yaw);
    };
  }
  return worker_.plan(
      {request, start, yaw},
      [this, on_planned, failure, alive = std::weak_ptr<bool>(alive_)](PlanWorker::Ticket ticket,
                                                                       PlanWorker::Result plan) {
        if (alive.lock()) (this->*on_planned)(ticket, std::move(plan), std::move(*failure));
      },
      std::move(after_plan));
}

void JobEngine::submit(const v1::JobSpec& spec, const std::string& client, std::uint64_t session,
                       SubmitDone done, const std::string& client_key) {
  auto reject = [&](const v1::Error& error) {
    v1::SubmitJobReply reply;
    reply.set_state(v1::JOB_STATE_REJECTED);
    *reply.mutable_error() = error;
    done(reply);
  };
  if (client_key.size() > kMaxClientKeyBytes) {
    return reject(make_error(v1::INVALID_ARGUMENT,
                             "submit_job.client_key is " + std::to_string(client_key.size()) +
                                 " bytes: give at most " + std::to_string(kMaxClientKeyBytes),
                             "submit_job.client_key"));
  }
  // A retry is answered before anything else: its job was accepted, whatever happened since.
  if (!client_key.empty()) {
    for (Submission& s : submissions_) {
      if (s.client != client || s.client_key != client_key) continue;
      if (!same_spec(s.spec, spec)) {
        return reject(make_error(v1::INVALID_ARGUMENT,
                                 "submit_job.client_key '" + client_key +
                                     "' names a job still being planned with another spec: a "
                                     "retry must send the same spec; a new job needs a new key",
                                 "submit_job.client_key"));
      }
      s.session = session;  // the retrying connection follows the job from now on
      s.retries.push_back(std::move(done));
      return;
    }
    std::optional<JobRecord> original;
    try {
      original = store_.find_by_client_key(client, client_key);
    } catch (const JournalError& e) {
      journal_failed(e.what());
    }
    if (original) {
      const v1::SubmitJobReply reply = answer_retry(*original, spec);
      if (reply.duplicate()) {
        spdlog::info("job {}: submitted again by {} with its client key", reply.job_id(), client);
        if (auto it = active_.find(reply.job_id()); it != active_.end())
          it->second.session = session;
      }
      return done(reply);
    }
  }
  if (shutting_down_) {
    return reject(make_error(v1::SHUTTING_DOWN, "the gateway is shutting down: no new jobs"));
  }
  if (estop_) {
    return reject(make_error(v1::ESTOP_ACTIVE,
                             "the e-stop is engaged: send ResetEStop before submitting jobs"));
  }
  if (!latest_.healthy) {
    return reject(make_error(v1::BACKEND_FAULT,
                             "the backend reports a fault and holds the arm: " + latest_.fault +
                                 "; no job starts until it is healthy again"));
  }
  if (const std::optional<std::string> why = journal_refusal())
    return reject(make_error(v1::JOURNAL_FAULT, *why));
  if (queued() + submissions_.size() >= options_.max_queue_depth) {
    return reject(make_error(v1::QUEUE_FULL,
                             "the job queue is full (" + std::to_string(options_.max_queue_depth) +
                                 " queued): wait for a job to finish or cancel one"));
  }
  auto request = to_motion_request(spec);
  if (!request) {
    spdlog::info("job from {} rejected: {}", client, request.error().message());
    return reject(request.error());
  }
  submissions_.push_back(
      {spec, std::move(*request), client, session, std::move(done), {}, client_key, {}});
  plan_next_submission();
}

void JobEngine::plan_next_submission() {
  if (submission_ticket_ || submissions_.empty()) return;
  // Plan from where the jobs before this one leave the arm.
  model::ServoDegrees start = backend_.last_commanded();
  if (!queue_.empty()) {
    start = active_.at(queue_.back()).plan->end;
  } else if (starting_) {
    start = active_.at(starting_->job_id).plan->end;
  } else if (running_) {
    start = active_.at(*running_).plan->end;
  }
  submissions_.front().planned_from = start;
  submission_ticket_ =
      plan_async(submissions_.front().request, start, &JobEngine::on_submission_planned);
}

void JobEngine::on_submission_planned(PlanWorker::Ticket ticket, PlanWorker::Result plan,
                                      std::optional<JobFailure> preflight_failure) {
  if (submission_ticket_ != ticket) return;  // abandoned, and already answered
  submission_ticket_.reset();
  Submission sub = std::move(submissions_.front());
  submissions_.pop_front();
  v1::SubmitJobReply reply;
  reply.set_state(v1::JOB_STATE_REJECTED);
  if (!latest_.healthy) {
    *reply.mutable_error() =
        make_error(v1::BACKEND_FAULT, "the backend reported a fault while the job was planned: " +
                                          latest_.fault + "; no job starts until it is healthy");
    answer(sub, reply);
    return plan_next_submission();
  }
  if (!journal_fault_.empty()) {  // it failed while the job was planned
    *reply.mutable_error() = make_error(v1::JOURNAL_FAULT, *journal_refusal());
    answer(sub, reply);
    return plan_next_submission();
  }
  if (!plan) {
    spdlog::info("job from {} rejected: {}", sub.client, plan.error().message);
    *reply.mutable_error() = to_error(plan.error());
    answer(sub, reply);
    return plan_next_submission();
  }
  if (preflight_failure) {
    spdlog::info("job from {} rejected: {}", sub.client, preflight_failure->message);
    *reply.mutable_error() = make_error(preflight_failure->code, preflight_failure->message);
    answer(sub, reply);
    return plan_next_submission();
  }
  const std::uint64_t id = store_.next_id();
  Active a{{}, std::move(sub.request), std::nullopt, {}, sub.session, 0, 0, 0, {}};
  a.planned_from = sub.planned_from;
  v1::Job& job = a.record.job;
  a.record.spec = std::move(sub.spec);
  job.set_job_id(id);
  job.set_kind(kind_of(a.record.spec));
  job.set_state(v1::JOB_STATE_QUEUED);
  job.set_label(a.record.spec.label());
  a.record.spec.clear_label();  // kept once, in the job
  job.set_submitted_by(sub.client);
  job.set_submitted_unix_s(unix_now_s());
  a.record.client_key = std::move(sub.client_key);
  a.record.backend = backend_.description();
  set_plan(a, std::move(*plan));
  // A job that waits is planned again when it starts: keep where it ends, not its frames.
  if (running_ || starting_ || !queue_.empty()) a.plan->frames = {};
  // On record before it is acknowledged: a journal that cannot take it refuses the job.
  if (!store_put(a.record)) {
    unjournaled_.erase(id);  // refused: nobody was told of it
    *reply.mutable_error() =
        make_error(v1::JOURNAL_FAULT, "the job was not queued: " + *journal_refusal());
    answer(sub, reply);
    return plan_next_submission();
  }
  auto [it, _] = active_.emplace(id, std::move(a));
  queue_.push_back(id);
  reply.set_job_id(id);
  reply.set_state(v1::JOB_STATE_QUEUED);
  spdlog::info("job {} ({}) from {} queued: {:.2f} s of motion", id,
               v1::JobKind_Name(it->second.record.job.kind()), sub.client,
               it->second.record.job.planned_duration_s());
  if (on_event_) on_event_(it->second.record.job, it->second.session);
  answer(sub, reply);
  start_next();
  plan_next_submission();
}

void JobEngine::reject_submissions(const v1::Error& error) {
  if (submission_ticket_) worker_.abandon(*submission_ticket_);
  submission_ticket_.reset();
  std::deque<Submission> answered = std::move(submissions_);
  submissions_.clear();
  v1::SubmitJobReply reply;
  reply.set_state(v1::JOB_STATE_REJECTED);
  *reply.mutable_error() = error;
  for (Submission& sub : answered) answer(sub, reply);
}

void JobEngine::start_next() {
  if (in_start_next_) return;  // finish() inside this loop re-enters
  in_start_next_ = true;
  // Nothing starts on a journal that cannot be written: on_state() ends the queue next frame.
  while (!running_ && !starting_ && !queue_.empty() && !estop_ && !shutting_down_ &&
         journal_fault_.empty()) {
    const std::uint64_t id = queue_.front();
    queue_.pop_front();
    Active& a = active_.at(id);
    const model::ServoDegrees from = backend_.last_commanded();
    if (!a.plan->frames.empty() && a.planned_from == from) {
      run(id);  // planned from exactly here a moment ago
      continue;
    }
    // Plan again from the arm's actual command (a job before may have ended early).
    starting_ = Starting{id, plan_async(a.request, from, &JobEngine::on_start_planned)};
  }
  in_start_next_ = false;
}

void JobEngine::on_start_planned(PlanWorker::Ticket ticket, PlanWorker::Result plan,
                                 std::optional<JobFailure> preflight_failure) {
  if (!starting_ || starting_->ticket != ticket) return;  // cancelled or ended meanwhile
  const std::uint64_t id = starting_->job_id;
  starting_.reset();
  if (!plan) {
    finish(id, v1::JOB_STATE_FAILED, to_error_code(plan.error().failure),
           "cannot start from the arm's present pose: " + plan.error().message);
  } else if (preflight_failure) {
    finish(id, v1::JOB_STATE_FAILED, preflight_failure->code,
           "planned again from the arm's present pose, " + preflight_failure->message);
  } else {
    set_plan(active_.at(id), std::move(*plan));
    run(id);
  }
  start_next();
}

void JobEngine::run(std::uint64_t id) {
  Active& a = active_.at(id);
  std::vector<Setpoint> setpoints;
  setpoints.reserve(a.plan->frames.size());
  a.first_seq = next_seq_;
  for (const model::ServoDegrees& f : a.plan->frames) setpoints.push_back({next_seq_++, f});
  a.last_seq = next_seq_ - 1;
  running_ = id;
  v1::Job& job = a.record.job;
  job.set_state(v1::JOB_STATE_RUNNING);
  job.set_phase(a.plan->phases.front().name);
  job.set_phase_index(0);
  job.set_progress(0.0);
  const model::ServoDegrees from = backend_.last_commanded();
  a.record.start_servo_deg.assign(from.begin(), from.end());
  spdlog::info("job {} running: {} servo frames, phases {}", id, setpoints.size(),
               a.plan->phases.size());
  emit(a);
  if (!journal_fault_.empty()) return;  // its start is not on record: it must not move
  if (setpoints.empty()) {
    job.set_started_s(latest_.time_s);
    finish(id, v1::JOB_STATE_SUCCEEDED, v1::ERROR_CODE_UNSPECIFIED, "");
    return;
  }
  backend_.push(setpoints);
}

void JobEngine::judge_placement(v1::Job& job, const Placement& placed,
                                const Eigen::Vector3d& p_place_m) const {
  job.set_place_error_mm(placed.error_m * 1e3);
  if (placed.error_m <= options_.place_tolerance_m) return;
  const Eigen::Vector3d at = placed.p_WO * 1e3, asked = p_place_m * 1e3;
  char text[320];
  std::snprintf(text, sizeof text,
                "the %s ended %.1f mm from the place point (%.1f, %.1f) mm, at (%.1f, %.1f, %.1f) "
                "mm%s: past limits.place_tolerance_mm (%.1f)",
                placed.object.c_str(), placed.error_m * 1e3, asked.x(), asked.y(), at.x(), at.y(),
                at.z(), placed.predicted ? " as the shadow twin predicts it" : "",
                options_.place_tolerance_m * 1e3);
  job.add_warnings(text);
  spdlog::warn("job {}: {}", job.job_id(), text);
}

v1::Job JobEngine::finish(std::uint64_t id, v1::JobState state, v1::ErrorCode code,
                          const std::string& message) {
  auto node = active_.extract(id);
  Active& a = node.mapped();
  v1::Job& job = a.record.job;
  const bool was_running = running_ && *running_ == id;
  if (was_running && state != v1::JOB_STATE_SUCCEEDED) backend_.hold();
  job.set_state(state);
  if (code != v1::ERROR_CODE_UNSPECIFIED) *job.mutable_error() = make_error(code, message);
  if (state == v1::JOB_STATE_SUCCEEDED) job.set_progress(1.0);
  job.set_finished_s(latest_.time_s);
  job.set_finished_unix_s(unix_now_s());
  for (v1::ObjectTelemetry& o : objects_of(latest_)) *job.add_final_objects() = std::move(o);
  if (state == v1::JOB_STATE_SUCCEEDED) {
    if (const std::optional<Placement> placed = supervisor_.placement(a.request, latest_, a.watch))
      judge_placement(job, *placed, std::get<PickPlaceRequest>(a.request).p_place_m);
  }
  if (was_running) running_.reset();
  if (state == v1::JOB_STATE_SUCCEEDED) {
    spdlog::info("job {} succeeded", id);
  } else {
    spdlog::warn("job {} {}: {}", id, to_string(state), message);
  }
  emit(a);  // the motion goes with the node; the store keeps the record
  return std::move(job);
}

void JobEngine::fail_running(const JobFailure& failure) {
  if (running_) finish(*running_, v1::JOB_STATE_FAILED, failure.code, failure.message);
  start_next();
}

Expected<v1::Job, v1::Error> JobEngine::cancel(std::uint64_t job_id, const std::string& client) {
  auto it = active_.find(job_id);
  if (it == active_.end()) {
    const std::optional<v1::Job> done = store_.get(job_id);
    if (!done) return not_found(job_id);
    return unexpected(make_error(
        v1::JOB_FINISHED,
        "job " + std::to_string(job_id) + " has already ended (" + to_string(done->state()) + ")",
        "job_id"));
  }
  if (starting_ && starting_->job_id == job_id) {
    worker_.abandon(starting_->ticket);
    starting_.reset();
  } else if (it->second.record.job.state() == v1::JOB_STATE_QUEUED) {
    std::erase(queue_, job_id);
  }
  v1::Job out =
      finish(job_id, v1::JOB_STATE_CANCELLED, v1::CANCELLED_BY_CLIENT, "cancelled by " + client);
  start_next();
  return out;
}

Expected<v1::Job, v1::Error> JobEngine::get(std::uint64_t job_id) const {
  auto it = active_.find(job_id);
  if (it != active_.end()) return it->second.record.job;
  if (auto kept = unjournaled_.find(job_id); kept != unjournaled_.end()) return kept->second.job;
  std::optional<v1::Job> job = store_.get(job_id);
  if (!job) return not_found(job_id);
  return *job;
}

v1::JobList JobEngine::list(const v1::ListJobs& request) const {
  v1::JobList out = store_.list(request);
  if (unjournaled_.empty()) return out;
  // What the store lacks: its older state out, the one the clients were told in, newest first.
  std::map<std::uint64_t, v1::Job, std::greater<>> merged;
  for (const v1::Job& j : out.jobs())
    if (unjournaled_.count(j.job_id()) == 0) merged.emplace(j.job_id(), j);
  const std::uint64_t next_page = out.next_before_job_id();  // older ones: a later page's
  for (const auto& [id, r] : unjournaled_) {
    if ((next_page == 0 || id >= next_page) && list_filter_matches(request, r.job))
      merged.emplace(id, r.job);
  }
  const std::uint32_t max = page_size(request);
  out.clear_jobs();
  for (const auto& [id, j] : merged) {
    if (out.jobs_size() == static_cast<int>(max)) {
      out.set_next_before_job_id(out.jobs(out.jobs_size() - 1).job_id());
      break;
    }
    *out.add_jobs() = j;
  }
  return out;
}

void JobEngine::end_all(v1::ErrorCode code, const std::string& why,
                        const std::string& not_started_prefix) {
  if (running_) finish(*running_, v1::JOB_STATE_FAILED, code, why);
  if (starting_) {
    worker_.abandon(starting_->ticket);
    const std::uint64_t id = starting_->job_id;
    starting_.reset();
    finish(id, v1::JOB_STATE_CANCELLED, code, not_started_prefix + why);
  }
  while (!queue_.empty()) {
    const std::uint64_t id = queue_.front();
    queue_.pop_front();
    finish(id, v1::JOB_STATE_CANCELLED, code, not_started_prefix + why);
  }
}

void JobEngine::estop(const std::string& reason, const std::string& client) {
  estop_ = true;
  backend_.hold();  // first: the journal's write must not delay the hold
  const std::string why = "e-stop by " + client + (reason.empty() ? std::string() : ": " + reason);
  spdlog::warn("{}", why);
  try {
    store_.record_estop({true, client, reason, unix_now_s()});
  } catch (const JournalError& e) {
    journal_failed(e.what());
  }
  end_all(v1::ESTOPPED, why, "");
  reject_submissions(
      make_error(v1::ESTOP_ACTIVE, why + " while the job was being planned: it was not queued"));
}

void JobEngine::reset_estop(const std::string& client) {
  if (!estop_) return;
  spdlog::info("e-stop reset by {}", client);
  try {
    store_.record_estop({false, client, "", unix_now_s()});
  } catch (const JournalError& e) {
    journal_failed(e.what());
  }
  estop_ = false;
}

std::size_t JobEngine::recover_after_restart() {
  std::vector<JobRecord> left;
  std::optional<EStopEvent> last_estop;
  try {
    left = store_.unfinished();
    last_estop = store_.last_estop();
  } catch (const JournalError& e) {
    journal_failed(e.what());
    return 0;
  }
  std::size_t ended = 0;
  for (JobRecord& r : left) {
    if (active_.count(r.job.job_id()) > 0) continue;  // this run's own: called late
    ++ended;
    v1::Job& job = r.job;
    std::string why;
    if (job.state() == v1::JOB_STATE_RUNNING) {
      job.set_state(v1::JOB_STATE_INTERRUPTED);
      why = "the gateway stopped while the job was running, in phase '" + job.phase() + "' (" +
            std::to_string(job.phase_index() + 1) + " of " + std::to_string(job.phase_count()) +
            "); the restarted gateway did not move the arm: look at it before submitting again";
    } else {
      job.set_state(v1::JOB_STATE_CANCELLED);
      why = "the gateway stopped before the job started: it was not run";
    }
    *job.mutable_error() = make_error(v1::GATEWAY_RESTARTED, why);
    job.set_finished_unix_s(unix_now_s());
    spdlog::warn("job {} {} (found unfinished in the journal): {}", job.job_id(),
                 to_string(job.state()), why);
    store_put(r);
    if (on_event_) on_event_(job, 0);
  }
  if (last_estop && last_estop->engaged) {
    estop_ = true;
    spdlog::warn(
        "the e-stop engaged by {} before the restart{} is still engaged: ResetEStop releases it",
        last_estop->by, last_estop->reason.empty() ? "" : " (" + last_estop->reason + ")");
  }
  return ended;
}

void JobEngine::shutdown(const std::string& reason) {
  shutting_down_ = true;
  backend_.hold();
  end_all(v1::SHUTTING_DOWN, reason, "");
  check_journal(/*now=*/true);  // a last try at what the journal lacks
  for (const auto& [id, r] : unjournaled_) {
    spdlog::warn(
        "job {} ended {} ({}) but the journal could not record it: a restarted gateway finds it "
        "as the journal last had it and ends it GATEWAY_RESTARTED",
        id, to_string(r.job.state()), r.job.error().message());
  }
  reject_submissions(make_error(
      v1::SHUTTING_DOWN, "the gateway is shutting down (" + reason + "): the job was not queued"));
}

void JobEngine::on_state(const BackendState& s) {
  latest_ = s;
  if (!journal_fault_.empty() && (running_ || starting_ || !queue_.empty())) {
    // Here, not inside the failed write: finish() writes again.
    end_all(v1::JOURNAL_FAULT, "the job journal cannot be written: " + journal_fault_,
            "not started: ");
    return;
  }
  check_journal();
  if (!s.healthy) {
    // One road: hold, end the running job and every queued one; nothing starts on a faulted arm.
    if (running_ || starting_ || !queue_.empty()) {
      end_all(v1::BACKEND_FAULT, "the backend reported a fault: " + s.fault, "not started: ");
    }
    return;
  }
  if (!running_) return;
  if (!s.refusal.empty())
    return fail_running({v1::BACKEND_FAULT, "the backend refused a setpoint: " + s.refusal});
  Active& a = active_.at(*running_);
  // A backend may name an older setpoint than it did a frame before (the emulator's pulses
  // matched to the setpoints alike at a phase's end): what was played stays played, and a
  // phase once announced is never announced again.
  a.executed_seq = std::max(a.executed_seq, s.executed_seq);
  if (a.executed_seq < a.first_seq) return;
  const Plan& plan = *a.plan;
  const int idx = static_cast<int>(std::min(a.executed_seq, a.last_seq) - a.first_seq);
  const int n = static_cast<int>(plan.frames.size());
  v1::Job& job = a.record.job;
  // Its clock starts at its first played frame, not when its setpoints were streamed: a link's
  // lead before the first frame plays is the link's, not the job's.
  if (job.started_s() == 0.0) job.set_started_s(s.time_s);
  job.set_progress(static_cast<double>(idx + 1) / n);
  // The phase first, so that a failure on this frame is recorded in the phase it happened in.
  const int phase = plan.phase_at(idx);
  const bool new_phase = static_cast<std::uint32_t>(phase) != job.phase_index();
  if (new_phase) {
    job.set_phase_index(static_cast<std::uint32_t>(phase));
    job.set_phase(plan.phases[phase].name);
  }
  if (auto failure = supervisor_.check_grasp(plan, idx, s, a.watch)) return fail_running(*failure);
  if (auto failure = supervisor_.check_tracking(s, a.watch)) return fail_running(*failure);
  if (new_phase) emit(a);
  if (a.executed_seq >= a.last_seq && supervisor_.arrived(s, a.watch)) {
    finish(*running_, v1::JOB_STATE_SUCCEEDED, v1::ERROR_CODE_UNSPECIFIED, "");
    start_next();
  }
}

}  // namespace braccio::gateway
