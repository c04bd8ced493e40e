#include "braccio/jobs/job_store.hpp"

#include <algorithm>

#include "braccio/api/job_states.hpp"

namespace braccio::gateway {

void InMemoryJobStore::put(const JobRecord& record) {
  const std::uint64_t id = record.job.job_id();
  auto it = jobs_.find(id);
  const bool was_final = it != jobs_.end() && is_final(it->second.job.state());
  jobs_.insert_or_assign(id, record);
  if (was_final || !is_final(record.job.state())) return;
  const std::size_t bytes = record.job.ByteSizeLong() + record.spec.ByteSizeLong();
  finished_.emplace_back(id, bytes);
  finished_bytes_ += bytes;
  while (!finished_.empty() && (finished_.size() > history_ || finished_bytes_ > history_bytes_)) {
    jobs_.erase(finished_.front().first);
    finished_bytes_ -= finished_.front().second;
    finished_.pop_front();
  }
}

std::optional<v1::Job> InMemoryJobStore::get(std::uint64_t job_id) const {
  auto it = jobs_.find(job_id);
  if (it == jobs_.end()) return std::nullopt;
  return it->second.job;
}

v1::JobList InMemoryJobStore::list(const v1::ListJobs& request) const {
  v1::JobList out;
  // At most 1000 in one answer: with bounded labels and names that stays far under any frame
  // limit a client accepts.
  const std::uint32_t max = request.max_jobs() == 0 ? 100 : std::min(request.max_jobs(), 1000u);
  for (auto it = jobs_.rbegin(); it != jobs_.rend() && out.jobs_size() < static_cast<int>(max);
       ++it) {
    if (!request.include_finished() && is_final(it->second.job.state())) continue;
    *out.add_jobs() = it->second.job;
  }
  return out;
}

}  // namespace braccio::gateway
