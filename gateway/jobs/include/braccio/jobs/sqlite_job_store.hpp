#pragma once
// SqliteJobStore: the job journal, one SQLite file (WAL mode) behind the JobStore seam.
//
// Every put and record_estop is one transaction, committed before it returns, so that a job is
// on disk before its QUEUED is acknowledged and each change before it is announced. With
// synchronous FULL (the default) a commit is fsynced: it survives a power cut as well as a
// crash; with NORMAL, WAL commits are fsynced only at checkpoints: they survive a crash of the
// gateway (kill -9) but the last ones may be lost with the power (the file stays consistent).
//
// Job ids continue from the largest in the file. Finished jobs beyond keep_jobs are pruned,
// oldest first; unfinished ones never. One writer: the gateway; others (braccio replay) open
// it read-only. Not thread-safe: one thread at a time (the gateway's io thread). A write that
// finds the file locked by another process waits 200 ms at most, then throws JournalError (the
// job engine's journal fault: the arm holds); a reader waits up to 2 s.
//
// Tables (readable with the sqlite3 shell): jobs (one row per job: its state and submission
// time as columns for ListJobs, the v1.Job and v1.JobSpec as protobuf blobs, client key,
// backend, start pose as text "M1,...,M6"), job_objects (where each object ended, per job: a
// copy for SQL of v1.Job.final_objects, without their predicted flag), poses (the named poses,
// v1.Pose blobs), estops (every e-stop and reset).
//
// The WAL is bounded: SQLite checkpoints it into the file once it holds kWalCheckpointPages
// pages, and truncates it to kWalLimitBytes after each checkpoint (journal_size_limit) instead
// of letting it keep its largest size; the WAL keeps those bytes, which the next commits reuse
// without asking the filesystem for more. A file SQLite cannot read (damaged, not a database)
// throws JournalError saying what to do with it (kCorruptAdvice); check() reads a journal
// without opening it for writing (braccio-gateway --check-journal).

#include <filesystem>
#include <functional>
#include <map>
#include <memory>

#include "braccio/jobs/job_store.hpp"

struct sqlite3;

namespace braccio::gateway {

class SqliteJobStore final : public JobStore {
 public:
  enum class Synchronous { kNormal, kFull };
  struct Options {
    Synchronous synchronous = Synchronous::kFull;
    std::uint64_t keep_jobs = 100000;  // finished jobs kept, at least 1
    bool read_only = false;            // for readers beside a running gateway (replay)
    // The SQLite VFS to open the file with (empty: the default). A seam: tests give one that
    // fills up as a small disk would.
    std::string vfs;
    // The free bytes on the filesystem holding the file (empty: statvfs of its directory).
    // A seam, with vfs, for a fake disk.
    std::function<std::uint64_t()> free_bytes;
  };
  static constexpr int kWalCheckpointPages = 256;          // 1 MiB of 4 KiB pages
  static constexpr std::int64_t kWalLimitBytes = 1 << 20;  // the WAL kept after a checkpoint

  /// What a gateway's journal at `path` holds, read-only (schema, jobs, integrity check), as a
  /// line for a person; throws JournalError as the constructor does, with the advice.
  static std::string check(const std::filesystem::path& path);

  /// Opens the journal at `path`, creating it (not its directory) unless read_only. Throws
  /// JournalError naming the file and why (not a journal, unreadable, a newer schema).
  SqliteJobStore(const std::filesystem::path& path, Options options);
  ~SqliteJobStore() override;
  SqliteJobStore(const SqliteJobStore&) = delete;
  SqliteJobStore& operator=(const SqliteJobStore&) = delete;

  std::uint64_t next_id() override { return next_id_++; }
  void put(const JobRecord& record) override;
  std::optional<v1::Job> get(std::uint64_t job_id) const override;
  std::optional<JobRecord> record(std::uint64_t job_id) const override;
  v1::JobList list(const v1::ListJobs& request) const override;
  std::optional<JobRecord> find_by_client_key(const std::string& client,
                                              const std::string& client_key) const override;
  std::vector<JobRecord> unfinished() const override;
  void record_estop(const EStopEvent& event) override;
  std::optional<EStopEvent> last_estop() const override;
  void put_pose(const v1::Pose& pose) override;
  bool delete_pose(const std::string& name) override;
  std::vector<v1::Pose> poses() const override;
  std::string description() const override;
  std::optional<StoreSpace> space() const override;
  void probe() override;

  const std::filesystem::path& path() const { return path_; }
  /// The file's bytes with its WAL's (for the benchmark).
  std::uintmax_t bytes_on_disk() const;
  /// The number of job rows.
  std::size_t size() const;

  static constexpr int kSchemaVersion = 1;

 private:
  class Statement;
  void exec(const char* sql) const;
  [[noreturn]] void fail(const std::string& what) const;
  Statement& prepared(const char* sql) const;
  JobRecord read_record(Statement& row, int first_column) const;
  void prune();

  std::filesystem::path path_;
  Options options_;
  sqlite3* db_ = nullptr;
  std::uint64_t next_id_ = 1;
  std::uint64_t finishes_since_prune_ = 0;
  mutable std::map<const char*, std::unique_ptr<Statement>> statements_;  // by their SQL's address
};

}  // namespace braccio::gateway
