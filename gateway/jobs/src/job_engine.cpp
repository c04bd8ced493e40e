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
                     EventCallback on_event)
    : planner_(planner),
      backend_(backend),
      store_(store),
      options_(options),
      on_event_(std::move(on_event)),
      supervisor_(backend.capabilities()),
      latest_(backend.latest()) {}

void JobEngine::emit(const Active& a) {
  store_.put(a.record);
  if (on_event_) on_event_(a.record.job, a.session);
}

const v1::Job* JobEngine::running() const {
  if (!running_) return nullptr;
  auto it = active_.find(*running_);
  return it == active_.end() ? nullptr : &it->second.record.job;
}

Expected<Plan, PlanError> JobEngine::plan_for(const Active& a,
                                              const model::ServoDegrees& start) const {
  return planner_.plan(a.request, start, supervisor_.object_yaw_near(a.request, latest_));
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

v1::SubmitJobReply JobEngine::submit(const v1::JobSpec& spec, const std::string& client,
                                     std::uint64_t session) {
  v1::SubmitJobReply reply;
  reply.set_state(v1::JOB_STATE_REJECTED);
  auto reject = [&](const v1::Error& error) {
    *reply.mutable_error() = error;
    return reply;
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
  if (queue_.size() >= options_.max_queue_depth) {
    return reject(make_error(v1::QUEUE_FULL,
                             "the job queue is full (" + std::to_string(options_.max_queue_depth) +
                                 " queued): wait for a job to finish or cancel one"));
  }
  auto request = to_motion_request(spec);
  if (!request) {
    spdlog::info("job from {} rejected: {}", client, request.error().message());
    return reject(request.error());
  }
  Active a{{}, *request, std::nullopt, session, 0, 0, {}};
  // Plan from where the jobs before this one leave the arm.
  model::ServoDegrees start = backend_.last_commanded();
  if (!queue_.empty()) {
    start = active_.at(queue_.back()).plan->end;
  } else if (running_) {
    start = active_.at(*running_).plan->end;
  }
  auto plan = plan_for(a, start);
  if (!plan) {
    spdlog::info("job from {} rejected: {}", client, plan.error().message);
    return reject(to_error(plan.error()));
  }
  const std::uint64_t id = store_.next_id();
  v1::Job& job = a.record.job;
  a.record.spec = spec;
  job.set_job_id(id);
  job.set_kind(kind_of(spec));
  job.set_state(v1::JOB_STATE_QUEUED);
  job.set_label(spec.label());
  job.set_submitted_by(client);
  set_plan(a, std::move(*plan));
  // A queued job is planned again when it starts: keep where it ends, not its frames.
  a.plan->frames = {};
  auto [it, _] = active_.emplace(id, std::move(a));
  queue_.push_back(id);
  reply.set_job_id(id);
  reply.set_state(v1::JOB_STATE_QUEUED);
  spdlog::info("job {} ({}) from {} queued: {:.2f} s of motion", id,
               v1::JobKind_Name(it->second.record.job.kind()), client,
               it->second.record.job.planned_duration_s());
  emit(it->second);
  start_next();
  return reply;
}

void JobEngine::start_next() {
  if (starting_) return;  // finish() inside this loop re-enters
  starting_ = true;
  while (!running_ && !queue_.empty() && !estop_ && !shutting_down_) {
    const std::uint64_t id = queue_.front();
    queue_.pop_front();
    Active& a = active_.at(id);
    // Plan again from the arm's actual command (a job before may have ended early).
    auto plan = plan_for(a, backend_.last_commanded());
    if (!plan) {
      finish(id, v1::JOB_STATE_FAILED, to_error_code(plan.error().failure),
             "cannot start from the arm's present pose: " + plan.error().message);
      continue;
    }
    set_plan(a, std::move(*plan));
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
      continue;
    }
    backend_.push(setpoints);
  }
  starting_ = false;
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
  if (it->second.record.job.state() == v1::JOB_STATE_QUEUED) std::erase(queue_, job_id);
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

void JobEngine::estop(const std::string& reason, const std::string& client) {
  estop_ = true;
  backend_.hold();
  const std::string why = "e-stop by " + client + (reason.empty() ? std::string() : ": " + reason);
  spdlog::warn("{}", why);
  if (running_) finish(*running_, v1::JOB_STATE_FAILED, v1::ESTOPPED, why);
  while (!queue_.empty()) {
    const std::uint64_t id = queue_.front();
    queue_.pop_front();
    finish(id, v1::JOB_STATE_CANCELLED, v1::ESTOPPED, why);
  }
}

void JobEngine::reset_estop(const std::string& client) {
  if (estop_) spdlog::info("e-stop reset by {}", client);
  estop_ = false;
}

void JobEngine::shutdown(const std::string& reason) {
  shutting_down_ = true;
  backend_.hold();
  if (running_) finish(*running_, v1::JOB_STATE_FAILED, v1::SHUTTING_DOWN, reason);
  while (!queue_.empty()) {
    const std::uint64_t id = queue_.front();
    queue_.pop_front();
    finish(id, v1::JOB_STATE_CANCELLED, v1::SHUTTING_DOWN, reason);
  }
}

void JobEngine::on_state(const BackendState& s) {
  latest_ = s;
  if (!running_) return;
  if (!s.healthy) {
    // One road: hold, end the running job and every queued one; nothing starts on a faulted arm.
    const std::string why = "the backend reported a fault: " + s.fault;
    finish(*running_, v1::JOB_STATE_FAILED, v1::BACKEND_FAULT, why);
    while (!queue_.empty()) {
      const std::uint64_t id = queue_.front();
      queue_.pop_front();
      finish(id, v1::JOB_STATE_CANCELLED, v1::BACKEND_FAULT, "not started: " + why);
    }
    return;
  }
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
