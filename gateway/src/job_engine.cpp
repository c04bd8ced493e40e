#include "braccio/gateway/job_engine.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <sstream>

#include "braccio/gateway/error.hpp"

namespace braccio::gateway {
namespace {

bool is_final(v1::JobState s) {
  return s == v1::JOB_STATE_SUCCEEDED || s == v1::JOB_STATE_FAILED ||
         s == v1::JOB_STATE_CANCELLED || s == v1::JOB_STATE_REJECTED;
}

const char* grasp_name(ObjectGrasp g) {
  switch (g) {
    case ObjectGrasp::kUnknown:
      return "unknown";
    case ObjectGrasp::kFree:
      return "free";
    case ObjectGrasp::kTouched:
      return "touched";
    case ObjectGrasp::kHeld:
      return "held";
    case ObjectGrasp::kSlipping:
      return "slipping";
    case ObjectGrasp::kDropped:
      return "dropped";
  }
  return "unknown";
}

std::string mm(const Eigen::Vector3d& p_m) {
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(1);
  s << "(" << p_m.x() * 1e3 << ", " << p_m.y() * 1e3 << ", " << p_m.z() * 1e3 << ") mm";
  return s.str();
}

}  // namespace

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
    default:
      break;
  }
  return "UNSPECIFIED";
}

JobEngine::JobEngine(const Planner& planner, Backend& backend, const LimitsConfig& limits,
                     EventCallback on_event)
    : planner_(planner),
      backend_(backend),
      limits_(limits),
      on_event_(std::move(on_event)),
      caps_(backend.capabilities()),
      latest_(backend.latest()) {}

void JobEngine::emit(const Record& r) {
  if (on_event_) on_event_(r.job, r.session);
}

JobEngine::Record* JobEngine::running_record() {
  if (!running_) return nullptr;
  auto it = jobs_.find(*running_);
  return it == jobs_.end() ? nullptr : &it->second;
}

const v1::Job* JobEngine::running() const {
  if (!running_) return nullptr;
  auto it = jobs_.find(*running_);
  return it == jobs_.end() ? nullptr : &it->second.job;
}

std::optional<double> JobEngine::object_yaw_near(const v1::JobSpec& spec) const {
  if (spec.kind_case() != v1::JobSpec::kPickPlace || !caps_.object_poses) return {};
  const v1::PointMm& p = spec.pick_place().pick();
  const Eigen::Vector3d pick(p.x_mm() * 1e-3, p.y_mm() * 1e-3, p.z_mm() * 1e-3);
  std::optional<double> yaw;
  double best = 0.04;  // within 40 mm of the pick point
  for (const ObjectReport& o : latest_.objects) {
    const double d = (o.X_WO.translation() - pick).head<2>().norm();
    if (d < best) {
      best = d;
      const Eigen::Matrix3d R = o.X_WO.rotation();
      yaw = std::atan2(R(1, 0), R(0, 0));
    }
  }
  return yaw;
}

v1::SubmitJobReply JobEngine::submit(const v1::JobSpec& spec, const std::string& client,
                                     std::uint64_t session) {
  v1::SubmitJobReply reply;
  reply.set_state(v1::JOB_STATE_REJECTED);
  if (shutting_down_) {
    *reply.mutable_error() =
        make_error(v1::SHUTTING_DOWN, "the gateway is shutting down: no new jobs");
    return reply;
  }
  if (estop_) {
    *reply.mutable_error() = make_error(
        v1::ESTOP_ACTIVE, "the e-stop is engaged: send ResetEStop before submitting jobs");
    return reply;
  }
  if (queue_.size() >= limits_.max_queue_depth) {
    *reply.mutable_error() = make_error(
        v1::QUEUE_FULL, "the job queue is full (" + std::to_string(limits_.max_queue_depth) +
                            " queued): wait for a job to finish or cancel one");
    return reply;
  }
  // Plan from where the jobs before this one leave the arm.
  model::ServoDegrees start = backend_.last_commanded();
  if (!queue_.empty()) {
    start = jobs_.at(queue_.back()).plan->end;
  } else if (const Record* r = running_ ? &jobs_.at(*running_) : nullptr) {
    start = r->plan->end;
  }
  auto plan = planner_.plan(spec, start, object_yaw_near(spec));
  if (!plan) {
    *reply.mutable_error() =
        make_error(plan.error().code, plan.error().message, plan.error().field);
    spdlog::info("job from {} rejected: {}", client, plan.error().message);
    return reply;
  }
  const std::uint64_t id = next_job_id_++;
  Record r;
  r.spec = spec;
  r.plan = std::move(*plan);
  r.session = session;
  r.job.set_job_id(id);
  r.job.set_kind(kind_of(spec));
  r.job.set_state(v1::JOB_STATE_QUEUED);
  r.job.set_label(spec.label());
  r.job.set_submitted_by(client);
  for (const PlanPhase& p : r.plan->phases) r.job.add_phases(p.name);
  for (const std::string& w : r.plan->warnings) r.job.add_warnings(w);
  r.job.set_phase_count(static_cast<std::uint32_t>(r.plan->phases.size()));
  r.job.set_planned_duration_s(r.plan->duration_s());
  auto [it, _] = jobs_.emplace(id, std::move(r));
  queue_.push_back(id);
  reply.set_job_id(id);
  reply.set_state(v1::JOB_STATE_QUEUED);
  spdlog::info("job {} ({}) from {} queued: {:.2f} s of motion", id,
               v1::JobKind_Name(it->second.job.kind()), client, it->second.plan->duration_s());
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
    Record& r = jobs_.at(id);
    // Plan again from the arm's actual command (a job before may have ended early).
    auto plan = planner_.plan(r.spec, backend_.last_commanded(), object_yaw_near(r.spec));
    if (!plan) {
      finish(r, v1::JOB_STATE_FAILED, plan.error().code,
             "cannot start from the arm's present pose: " + plan.error().message);
      continue;
    }
    r.plan = std::move(*plan);
    r.job.clear_phases();
    for (const PlanPhase& p : r.plan->phases) r.job.add_phases(p.name);
    r.job.clear_warnings();
    for (const std::string& w : r.plan->warnings) r.job.add_warnings(w);
    r.job.set_phase_count(static_cast<std::uint32_t>(r.plan->phases.size()));
    r.job.set_planned_duration_s(r.plan->duration_s());
    std::vector<Setpoint> setpoints;
    setpoints.reserve(r.plan->frames.size());
    r.first_seq = next_seq_;
    for (const model::ServoDegrees& f : r.plan->frames) setpoints.push_back({next_seq_++, f});
    r.last_seq = next_seq_ - 1;
    running_ = id;
    r.job.set_state(v1::JOB_STATE_RUNNING);
    r.job.set_phase(r.plan->phases.front().name);
    r.job.set_phase_index(0);
    r.job.set_progress(0.0);
    r.job.set_started_s(latest_.time_s);
    spdlog::info("job {} running: {} frames, phases {}", id, setpoints.size(),
                 r.plan->phases.size());
    emit(r);
    if (setpoints.empty()) {
      finish(r, v1::JOB_STATE_SUCCEEDED, v1::ERROR_CODE_UNSPECIFIED, "");
      continue;
    }
    backend_.push(setpoints);
  }
  starting_ = false;
}

void JobEngine::finish(Record& r, v1::JobState state, v1::ErrorCode code,
                       const std::string& message) {
  const bool was_running = running_ && *running_ == r.job.job_id();
  if (was_running && state != v1::JOB_STATE_SUCCEEDED) backend_.hold();
  r.job.set_state(state);
  if (code != v1::ERROR_CODE_UNSPECIFIED) *r.job.mutable_error() = make_error(code, message);
  if (state == v1::JOB_STATE_SUCCEEDED) r.job.set_progress(1.0);
  r.job.set_finished_s(latest_.time_s);
  if (was_running) running_.reset();
  if (state == v1::JOB_STATE_SUCCEEDED) {
    spdlog::info("job {} succeeded", r.job.job_id());
  } else {
    spdlog::warn("job {} {}: {}", r.job.job_id(), to_string(state), message);
  }
  r.plan.reset();  // the motion is not needed any more (the spec stays for GetJob)
  finished_.push_back(r.job.job_id());
  emit(r);
  trim_history();
}

void JobEngine::trim_history() {
  while (finished_.size() > limits_.job_history) {
    jobs_.erase(finished_.front());
    finished_.pop_front();
  }
}

Expected<v1::Job, v1::Error> JobEngine::cancel(std::uint64_t job_id, const std::string& client) {
  auto it = jobs_.find(job_id);
  if (it == jobs_.end()) {
    return unexpected(make_error(
        v1::JOB_NOT_FOUND, "no job " + std::to_string(job_id) + " (ListJobs shows the known ones)",
        "job_id"));
  }
  Record& r = it->second;
  if (is_final(r.job.state())) {
    return unexpected(make_error(
        v1::JOB_FINISHED,
        "job " + std::to_string(job_id) + " has already ended (" + to_string(r.job.state()) + ")",
        "job_id"));
  }
  if (r.job.state() == v1::JOB_STATE_QUEUED) {
    std::erase(queue_, job_id);
  }
  finish(r, v1::JOB_STATE_CANCELLED, v1::CANCELLED_BY_CLIENT, "cancelled by " + client);
  v1::Job out = r.job;
  start_next();
  return out;
}

Expected<v1::Job, v1::Error> JobEngine::get(std::uint64_t job_id) const {
  auto it = jobs_.find(job_id);
  if (it == jobs_.end()) {
    return unexpected(make_error(
        v1::JOB_NOT_FOUND, "no job " + std::to_string(job_id) + " (ListJobs shows the known ones)",
        "job_id"));
  }
  return it->second.job;
}

v1::JobList JobEngine::list(const v1::ListJobs& request) const {
  v1::JobList out;
  const std::uint32_t max = request.max_jobs() == 0 ? 100 : request.max_jobs();
  for (auto it = jobs_.rbegin(); it != jobs_.rend() && out.jobs_size() < static_cast<int>(max);
       ++it) {
    if (!request.include_finished() && is_final(it->second.job.state())) continue;
    *out.add_jobs() = it->second.job;
  }
  return out;
}

void JobEngine::estop(const std::string& reason, const std::string& client) {
  estop_ = true;
  backend_.hold();
  const std::string why = "e-stop by " + client + (reason.empty() ? std::string() : ": " + reason);
  spdlog::warn("{}", why);
  if (Record* r = running_record()) finish(*r, v1::JOB_STATE_FAILED, v1::ESTOPPED, why);
  while (!queue_.empty()) {
    Record& q = jobs_.at(queue_.front());
    queue_.pop_front();
    finish(q, v1::JOB_STATE_CANCELLED, v1::ESTOPPED, why);
  }
}

void JobEngine::reset_estop(const std::string& client) {
  if (estop_) spdlog::info("e-stop reset by {}", client);
  estop_ = false;
}

void JobEngine::shutdown(const std::string& reason) {
  shutting_down_ = true;
  backend_.hold();
  if (Record* r = running_record()) finish(*r, v1::JOB_STATE_FAILED, v1::SHUTTING_DOWN, reason);
  while (!queue_.empty()) {
    Record& q = jobs_.at(queue_.front());
    queue_.pop_front();
    finish(q, v1::JOB_STATE_CANCELLED, v1::SHUTTING_DOWN, reason);
  }
}

void JobEngine::on_state(const BackendState& s) {
  latest_ = s;
  Record* r = running_record();
  if (!r) return;
  if (!s.healthy) {
    finish(*r, v1::JOB_STATE_FAILED, v1::BACKEND_FAULT, "the backend reported a fault: " + s.fault);
    start_next();
    return;
  }
  if (!s.refusal.empty()) {
    finish(*r, v1::JOB_STATE_FAILED, v1::BACKEND_FAULT,
           "the backend refused a setpoint: " + s.refusal);
    start_next();
    return;
  }
  if (s.executed_seq < r->first_seq) return;
  const Plan& plan = *r->plan;
  const int idx = static_cast<int>(std::min(s.executed_seq, r->last_seq) - r->first_seq);
  const int n = static_cast<int>(plan.frames.size());
  r->job.set_progress(static_cast<double>(idx + 1) / n);

  // Grasp checks (a backend that can tell).
  if (plan.grasp && caps_.grasp_state) {
    const GraspCheck& g = *plan.grasp;
    if (idx >= g.held_from && idx < g.held_until) {
      if (r->watched.empty()) {
        const ObjectReport* held = nullptr;
        for (const ObjectReport& o : s.objects) {
          if (o.grasp == ObjectGrasp::kHeld || o.grasp == ObjectGrasp::kSlipping) {
            if (!held || o.name == g.object_hint) held = &o;
          }
        }
        if (!held) {
          std::string seen;
          for (const ObjectReport& o : s.objects) {
            seen += (seen.empty() ? "" : ", ") + o.name + " " + grasp_name(o.grasp) + " at " +
                    mm(o.X_WO.translation());
          }
          finish(*r, v1::JOB_STATE_FAILED, v1::GRASP_FAILED,
                 "nothing grasped: the gripper closed at " + mm(g.p_pick_m) +
                     " and lifted, but holds no object" +
                     (seen.empty() ? std::string() : " (" + seen + ")") +
                     "; give the pick point at the object's centre");
          start_next();
          return;
        }
        r->watched = held->name;
      } else {
        for (const ObjectReport& o : s.objects) {
          if (o.name != r->watched) continue;
          if (o.grasp == ObjectGrasp::kDropped || o.grasp == ObjectGrasp::kFree) {
            finish(*r, v1::JOB_STATE_FAILED, v1::OBJECT_DROPPED,
                   "the " + o.name + " left the gripper during '" +
                       plan.phases[plan.phase_at(idx)].name + "' (now " + grasp_name(o.grasp) +
                       " at " + mm(o.X_WO.translation()) +
                       "); lower the speed fraction or squeeze harder");
            start_next();
            return;
          }
        }
      }
    }
  }

  const int phase = plan.phase_at(idx);
  if (static_cast<std::uint32_t>(phase) != r->job.phase_index()) {
    r->job.set_phase_index(static_cast<std::uint32_t>(phase));
    r->job.set_phase(plan.phases[phase].name);
    emit(*r);
  }
  if (s.executed_seq >= r->last_seq) {
    // Where the arm can be measured, the job ends once it has arrived (within 1 servo degree on
    // M1..M5), or after half a second of settling at most.
    if (s.measured && ++r->settle_frames < 25) {
      double off = 0.0;
      for (int i = 0; i < model::kArmJointCount; ++i)
        off = std::max(off, std::abs((*s.measured)[i] - s.commanded[i]));
      if (off > 1.0) return;
    }
    finish(*r, v1::JOB_STATE_SUCCEEDED, v1::ERROR_CODE_UNSPECIFIED, "");
    start_next();
  }
}

}  // namespace braccio::gateway
