#include "braccio/jobs/job_store.hpp"

#include <algorithm>
#include <chrono>

#include "braccio/api/job_states.hpp"

namespace braccio::gateway {

std::uint32_t page_size(const v1::ListJobs& request) {
  return request.max_jobs() == 0 ? 100 : std::min(request.max_jobs(), 1000u);
}

bool list_filter_matches(const v1::ListJobs& request, const v1::Job& job) {
  if (request.before_job_id() != 0 && job.job_id() >= request.before_job_id()) return false;
  if (request.states_size() > 0) {
    if (std::find(request.states().begin(), request.states().end(), job.state()) ==
        request.states().end())
      return false;
  } else if (!request.include_finished() && is_final(job.state())) {
    return false;
  }
  if (request.since_unix_s() > 0.0 && job.submitted_unix_s() < request.since_unix_s()) return false;
  if (request.until_unix_s() > 0.0 && job.submitted_unix_s() >= request.until_unix_s())
    return false;
  return true;
}

double unix_now_s() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

void InMemoryJobStore::put(const JobRecord& record) {
  const std::uint64_t id = record.job.job_id();
  auto it = jobs_.find(id);
  const bool was_final = it != jobs_.end() && is_final(it->second.job.state());
  if (it == jobs_.end()) {
    if (!record.client_key.empty())
      by_client_key_[{record.job.submitted_by(), record.client_key}] = id;
    jobs_.emplace(id, record);
  } else {
    // The spec and the key are the first put's.
    JobRecord& kept = it->second;
    kept.job = record.job;
    kept.backend = record.backend;
    kept.start_servo_deg = record.start_servo_deg;
  }
  if (was_final || !is_final(record.job.state())) return;
  const std::size_t bytes = record.job.ByteSizeLong() + record.spec.ByteSizeLong();
  finished_.emplace_back(id, bytes);
  finished_bytes_ += bytes;
  while (!finished_.empty() && (finished_.size() > history_ || finished_bytes_ > history_bytes_)) {
    forget(finished_.front().first);
    finished_bytes_ -= finished_.front().second;
    finished_.pop_front();
  }
}

void InMemoryJobStore::forget(std::uint64_t job_id) {
  auto it = jobs_.find(job_id);
  if (it == jobs_.end()) return;
  if (!it->second.client_key.empty())
    by_client_key_.erase({it->second.job.submitted_by(), it->second.client_key});
  jobs_.erase(it);
}

std::optional<v1::Job> InMemoryJobStore::get(std::uint64_t job_id) const {
  auto it = jobs_.find(job_id);
  if (it == jobs_.end()) return std::nullopt;
  return it->second.job;
}

std::optional<JobRecord> InMemoryJobStore::record(std::uint64_t job_id) const {
  auto it = jobs_.find(job_id);
  if (it == jobs_.end()) return std::nullopt;
  return it->second;
}

v1::JobList InMemoryJobStore::list(const v1::ListJobs& request) const {
  v1::JobList out;
  const std::uint32_t max = page_size(request);
  for (auto it = jobs_.rbegin(); it != jobs_.rend(); ++it) {
    if (!list_filter_matches(request, it->second.job)) continue;
    if (out.jobs_size() == static_cast<int>(max)) {
      out.set_next_before_job_id(out.jobs(out.jobs_size() - 1).job_id());
      break;
    }
    *out.add_jobs() = it->second.job;
  }
  return out;
}

std::optional<JobRecord> InMemoryJobStore::find_by_client_key(const std::string& client,
                                                              const std::string& client_key) const {
  auto it = by_client_key_.find({client, client_key});
  if (it == by_client_key_.end()) return std::nullopt;
  return record(it->second);
}

std::vector<JobRecord> InMemoryJobStore::unfinished() const {
  std::vector<JobRecord> out;
  for (const auto& [id, r] : jobs_) {
    if (!is_final(r.job.state())) out.push_back(r);
  }
  return out;
}

std::vector<v1::Pose> InMemoryJobStore::poses() const {
  std::vector<v1::Pose> out;
  for (const auto& [name, pose] : poses_) out.push_back(pose);
  return out;
}

}  // namespace braccio::gateway
