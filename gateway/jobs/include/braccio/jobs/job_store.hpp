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

/// Every unfinished job, and the last finished ones: at most `history` of them, and at most
/// `history_bytes` of their records (a finished trajectory's spec may be a megabyte).
class InMemoryJobStore final : public JobStore {
 public:
  static constexpr std::size_t kDefaultHistoryBytes = 64u << 20;
  explicit InMemoryJobStore(std::size_t history, std::size_t history_bytes = kDefaultHistoryBytes)
      : history_(history), history_bytes_(history_bytes) {}

  std::uint64_t next_id() override { return next_id_++; }
  void put(const JobRecord& record) override;
  std::optional<v1::Job> get(std::uint64_t job_id) const override;
  v1::JobList list(const v1::ListJobs& request) const override;
  std::size_t size() const { return jobs_.size(); }
  /// The bytes of the finished records kept.
  std::size_t finished_bytes() const { return finished_bytes_; }

 private:
  std::size_t history_;
  std::size_t history_bytes_;
  std::size_t finished_bytes_ = 0;
  std::uint64_t next_id_ = 1;
  std::map<std::uint64_t, JobRecord> jobs_;
  std::deque<std::pair<std::uint64_t, std::size_t>> finished_;  // id, bytes; in finishing order
};

}  // namespace braccio::gateway
