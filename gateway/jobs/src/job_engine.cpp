#include "braccio/jobs/job_engine.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>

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

}  // namespace

JobEngine::JobEngine(const Planner& planner, Backend& backend, JobStore& store, Options options,
                     EventCallback on_event, Post post)
    : backend_(backend),
      store_(store),
      options_(options),
      on_event_(std::move(on_event)),
      supervisor_(backend.capabilities()),
      latest_(backend.latest()),
      worker_(planner, options.max_planning_s, std::move(post)) {}

JobEngine::~JobEngine() { *alive_ = false; }

void JobEngine::emit(const Active& a) {
  store_.put(a.record);
  if (on_event_) on_event_(a.record.job, a.session);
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
                                         const model::ServoDegrees& start,
                                         void (JobEngine::*on_planned)(PlanWorker::Ticket,
                                                                       PlanWorker::Result)) {
  return worker_.plan({request, start, supervisor_.object_yaw_near(request, latest_)},
                      [this, on_planned, alive = std::weak_ptr<bool>(alive_)](
                          PlanWorker::Ticket ticket, PlanWorker::Result plan) {
                        if (alive.lock()) (this->*on_planned)(ticket, std::move(plan));
                      });
}

void JobEngine::submit(const v1::JobSpec& spec, const std::string& client, std::uint64_t session,
                       SubmitDone done) {
  auto reject = [&](const v1::Error& error) {
    v1::SubmitJobReply reply;
    reply.set_state(v1::JOB_STATE_REJECTED);
    *reply.mutable_error() = error;
    done(reply);
  };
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
  submissions_.push_back({spec, std::move(*request), client, session, std::move(done), {}});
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

void JobEngine::on_submission_planned(PlanWorker::Ticket ticket, PlanWorker::Result plan) {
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
    sub.done(reply);
    return plan_next_submission();
  }
  if (!plan) {
    spdlog::info("job from {} rejected: {}", sub.client, plan.error().message);
    *reply.mutable_error() = to_error(plan.error());
    sub.done(reply);
    return plan_next_submission();
  }
  const std::uint64_t id = store_.next_id();
  Active a{{}, std::move(sub.request), std::nullopt, {}, sub.session, 0, 0, {}};
  a.planned_from = sub.planned_from;
  v1::Job& job = a.record.job;
  a.record.spec = std::move(sub.spec);
  job.set_job_id(id);
  job.set_kind(kind_of(a.record.spec));
  job.set_state(v1::JOB_STATE_QUEUED);
  job.set_label(a.record.spec.label());
  a.record.spec.clear_label();  // kept once, in the job
  job.set_submitted_by(sub.client);
  set_plan(a, std::move(*plan));
  // A job that waits is planned again when it starts: keep where it ends, not its frames.
  if (running_ || starting_ || !queue_.empty()) a.plan->frames = {};
  auto [it, _] = active_.emplace(id, std::move(a));
  queue_.push_back(id);
  reply.set_job_id(id);
  reply.set_state(v1::JOB_STATE_QUEUED);
  spdlog::info("job {} ({}) from {} queued: {:.2f} s of motion", id,
               v1::JobKind_Name(it->second.record.job.kind()), sub.client,
               it->second.record.job.planned_duration_s());
  emit(it->second);
  sub.done(reply);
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
  for (Submission& sub : answered) sub.done(reply);
}

void JobEngine::start_next() {
  if (in_start_next_) return;  // finish() inside this loop re-enters
  in_start_next_ = true;
  while (!running_ && !starting_ && !queue_.empty() && !estop_ && !shutting_down_) {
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

void JobEngine::on_start_planned(PlanWorker::Ticket ticket, PlanWorker::Result plan) {
  if (!starting_ || starting_->ticket != ticket) return;  // cancelled or ended meanwhile
  const std::uint64_t id = starting_->job_id;
  starting_.reset();
  if (!plan) {
    finish(id, v1::JOB_STATE_FAILED, to_error_code(plan.error().failure),
           "cannot start from the arm's present pose: " + plan.error().message);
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
  job.set_started_s(latest_.time_s);
  spdlog::info("job {} running: {} servo frames, phases {}", id, setpoints.size(),
               a.plan->phases.size());
  emit(a);
  if (setpoints.empty()) {
    finish(id, v1::JOB_STATE_SUCCEEDED, v1::ERROR_CODE_UNSPECIFIED, "");
    return;
  }
  backend_.push(setpoints);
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
  std::optional<v1::Job> job = store_.get(job_id);
  if (!job) return not_found(job_id);
  return *job;
}

v1::JobList JobEngine::list(const v1::ListJobs& request) const { return store_.list(request); }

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
  backend_.hold();
  const std::string why = "e-stop by " + client + (reason.empty() ? std::string() : ": " + reason);
  spdlog::warn("{}", why);
  end_all(v1::ESTOPPED, why, "");
  reject_submissions(
      make_error(v1::ESTOP_ACTIVE, why + " while the job was being planned: it was not queued"));
}

void JobEngine::reset_estop(const std::string& client) {
  if (estop_) spdlog::info("e-stop reset by {}", client);
  estop_ = false;
}

void JobEngine::shutdown(const std::string& reason) {
  shutting_down_ = true;
  backend_.hold();
  end_all(v1::SHUTTING_DOWN, reason, "");
  reject_submissions(make_error(
      v1::SHUTTING_DOWN, "the gateway is shutting down (" + reason + "): the job was not queued"));
}

void JobEngine::on_state(const BackendState& s) {
  latest_ = s;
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
  if (s.executed_seq < a.first_seq) return;
  const Plan& plan = *a.plan;
  const int idx = static_cast<int>(std::min(s.executed_seq, a.last_seq) - a.first_seq);
  const int n = static_cast<int>(plan.frames.size());
  v1::Job& job = a.record.job;
  job.set_progress(static_cast<double>(idx + 1) / n);
  // The phase first, so that a failure on this frame is recorded in the phase it happened in.
  const int phase = plan.phase_at(idx);
  const bool new_phase = static_cast<std::uint32_t>(phase) != job.phase_index();
  if (new_phase) {
    job.set_phase_index(static_cast<std::uint32_t>(phase));
    job.set_phase(plan.phases[phase].name);
  }
  if (auto failure = supervisor_.check_grasp(plan, idx, s, a.watch)) return fail_running(*failure);
  if (new_phase) emit(a);
  if (s.executed_seq >= a.last_seq && supervisor_.arrived(s, a.watch)) {
    finish(*running_, v1::JOB_STATE_SUCCEEDED, v1::ERROR_CODE_UNSPECIFIED, "");
    start_next();
  }
}

}  // namespace braccio::gateway
