#pragma once
// JobStore: where the jobs' records live for GetJob and ListJobs, and where job ids come from.
// The engine writes every change of a job here (put) before it announces it. In memory now;
// the journal (SQLite) implements the same interface so that records and ids survive restarts.

#include <cstdint>
#include <deque>
#include <map>
#include <optional>

#include "braccio/api.hpp"

namespace braccio::gateway {

struct JobRecord {
  v1::Job job;
  v1::JobSpec spec;
};

class JobStore {
 public:
  virtual ~JobStore() = default;
  /// A new job id, never handed out before.
  virtual std::uint64_t next_id() = 0;
  /// Inserts or replaces the record of record.job.job_id().
  virtual void put(const JobRecord& record) = 0;
  virtual std::optional<v1::Job> get(std::uint64_t job_id) const = 0;
  /// Newest first, at most request.max_jobs() (0: 100; never more than 1000), finished ones
  /// only if asked.
  virtual v1::JobList list(const v1::ListJobs& request) const = 0;
};

/// Every unfinished job, and the last `history` finished ones.
class InMemoryJobStore final : public JobStore {
 public:
  explicit InMemoryJobStore(std::size_t history) : history_(history) {}

  std::uint64_t next_id() override { return next_id_++; }
  void put(const JobRecord& record) override;
  std::optional<v1::Job> get(std::uint64_t job_id) const override;
  v1::JobList list(const v1::ListJobs& request) const override;
  std::size_t size() const { return jobs_.size(); }

 private:
  std::size_t history_;
  std::uint64_t next_id_ = 1;
  std::map<std::uint64_t, JobRecord> jobs_;
  std::deque<std::uint64_t> finished_;  // in the order they finished
};

}  // namespace braccio::gateway
