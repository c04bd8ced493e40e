#pragma once
// JobStore: where the jobs' records live for GetJob and ListJobs, and where job ids come from.
// The engine writes every change of a job here (put), and every e-stop and reset
// (record_estop), before it announces or acknowledges it. Two stores: InMemoryJobStore (below:
// lost at exit) and SqliteJobStore (sqlite_job_store.hpp: the journal, so that records, ids,
// client keys and a latched e-stop survive restarts).

#include <cstdint>
#include <deque>
#include <map>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "braccio/api.hpp"

namespace braccio::gateway {

struct JobRecord {
  v1::Job job;
  v1::JobSpec spec;        // as submitted, its label kept once, in job
  std::string client_key;  // SubmitJob.client_key (empty: none); unique per job.submitted_by
  std::string backend;     // the backend it was accepted on ("twin: scene ..., pacing max")
  std::vector<double> start_servo_deg;  // M1..M6 commanded when it started (empty before)
};

/// An e-stop engaged or released.
struct EStopEvent {
  bool engaged = false;  // true: EStop; false: ResetEStop
  std::string by;        // the client identity
  std::string reason;
  double unix_s = 0.0;
};

/// Where a store grows: the free bytes of its filesystem and its write-ahead log's size.
struct StoreSpace {
  std::uint64_t free_bytes = 0;
  std::uint64_t wal_bytes = 0;
};

class JobStore {
 public:
  virtual ~JobStore() = default;
  /// A new job id, never handed out before (by this store's file, across restarts too).
  virtual std::uint64_t next_id() = 0;
  /// Inserts or replaces the record of record.job.job_id(). The spec and the client key are
  /// those of the first put. Durable once it returns (the journal); throws JournalError if not.
  virtual void put(const JobRecord& record) = 0;
  virtual std::optional<v1::Job> get(std::uint64_t job_id) const = 0;
  virtual std::optional<JobRecord> record(std::uint64_t job_id) const = 0;
  /// Newest first, filtered and paged as the request says (list_filter_matches, page_size).
  virtual v1::JobList list(const v1::ListJobs& request) const = 0;
  /// The job `client` submitted with `client_key` (not empty), if any is kept.
  virtual std::optional<JobRecord> find_by_client_key(const std::string& client,
                                                      const std::string& client_key) const = 0;
  /// Every record not final, oldest first: after a restart, what was queued and running.
  virtual std::vector<JobRecord> unfinished() const = 0;
  /// Durable once it returns, as put.
  virtual void record_estop(const EStopEvent& event) = 0;
  /// The last one recorded, if any.
  virtual std::optional<EStopEvent> last_estop() const = 0;
  /// Named poses (SavePose): one per name, replaced by name. Durable once it returns, as put.
  virtual void put_pose(const v1::Pose& pose) = 0;
  /// False if there was none of that name.
  virtual bool delete_pose(const std::string& name) = 0;
  /// Every one, by name.
  virtual std::vector<v1::Pose> poses() const = 0;
  /// For the log: "in memory (lost at exit)", "journal PATH (...)".
  virtual std::string description() const = 0;
  /// Where it grows; nothing for a store in memory (it has no disk to fill).
  virtual std::optional<StoreSpace> space() const { return std::nullopt; }
  /// One small write, to learn whether a store that threw JournalError can be written again;
  /// throws JournalError if not.
  virtual void probe() {}
};

/// The journal could not be opened, read or written; the message names the file and why.
class JournalError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// ListJobs' page size: max_jobs, 0 meaning 100, never more than 1000 (with bounded labels and
/// names that stays far under any frame limit a client accepts).
std::uint32_t page_size(const v1::ListJobs& request);
/// Whether `job` passes the request's filters (states or include_finished, the time bounds and
/// before_job_id), paging aside.
bool list_filter_matches(const v1::ListJobs& request, const v1::Job& job);
/// Wall-clock seconds since the Unix epoch (the Job's submitted_unix_s and finished_unix_s).
double unix_now_s();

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
  std::optional<JobRecord> record(std::uint64_t job_id) const override;
  v1::JobList list(const v1::ListJobs& request) const override;
  std::optional<JobRecord> find_by_client_key(const std::string& client,
                                              const std::string& client_key) const override;
  std::vector<JobRecord> unfinished() const override;
  void record_estop(const EStopEvent& event) override { last_estop_ = event; }
  std::optional<EStopEvent> last_estop() const override { return last_estop_; }
  void put_pose(const v1::Pose& pose) override { poses_[pose.name()] = pose; }
  bool delete_pose(const std::string& name) override { return poses_.erase(name) > 0; }
  std::vector<v1::Pose> poses() const override;
  std::string description() const override { return "in memory (lost at exit)"; }

  std::size_t size() const { return jobs_.size(); }
  /// The bytes of the finished records kept.
  std::size_t finished_bytes() const { return finished_bytes_; }

 private:
  void forget(std::uint64_t job_id);

  std::size_t history_;
  std::size_t history_bytes_;
  std::size_t finished_bytes_ = 0;
  std::uint64_t next_id_ = 1;
  std::map<std::uint64_t, JobRecord> jobs_;
  std::deque<std::pair<std::uint64_t, std::size_t>> finished_;  // id, bytes; in finishing order
  std::map<std::pair<std::string, std::string>, std::uint64_t> by_client_key_;
  std::optional<EStopEvent> last_estop_;
  std::map<std::string, v1::Pose> poses_;
};

}  // namespace braccio::gateway
