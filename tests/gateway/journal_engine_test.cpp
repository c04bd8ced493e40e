// The job engine on the SQLite journal (a real file) and a fake backend: every change on
// record before it is announced or answered, what a restarted engine does with the jobs the
// journal left unfinished, and client keys (no duplicate on a retry, across a restart too).

#include <gtest/gtest.h>
#include <sqlite3.h>

#include <algorithm>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "braccio/jobs/job_engine.hpp"
#include "braccio/jobs/sqlite_job_store.hpp"
#include "fake_backend.hpp"
#include "job_engine_rig.hpp"
#include "small_disk_vfs.hpp"
#include "temp_dir.hpp"

namespace braccio::gateway {
namespace {

using test_support::FakeBackend;
using test_support::home;
using test_support::JobEngineRig;
using test_support::SmallDisk;
using test_support::TempDir;
using Event = JobEngineRig::Event;

v1::JobSpec joint_move(double base_deg) {
  v1::JobSpec spec;
  for (double d : {base_deg, 80.0, 110.0, 100.0, 90.0, 40.0})
    spec.mutable_joint_move()->add_servo_deg(d);
  spec.mutable_joint_move()->set_speed_fraction(0.3);
  spec.set_label("move to " + std::to_string(base_deg));
  return spec;
}

struct LifeParts {
  SqliteJobStore store;
  FakeBackend backend;
};

// One gateway's life on a journal file: the store, a fake backend (measuring nothing), the engine.
class Life : public LifeParts, public JobEngineRig {
 public:
  explicit Life(const std::filesystem::path& file, SqliteJobStore::Options store_options = {},
                JobEngine::Options options = {})
      : LifeParts{SqliteJobStore(file, std::move(store_options)),
                  FakeBackend(BackendCapabilities{}, home())},
        JobEngineRig(backend, store, options) {}
};

// A journal on a small disk (small_disk_vfs.hpp), retried at every frame.
SqliteJobStore::Options on(const SmallDisk& disk) {
  SqliteJobStore::Options o;
  o.vfs = disk.name();
  o.free_bytes = disk.free_fn();
  return o;
}
JobEngine::Options reserving(std::uint64_t min_free_bytes) {
  JobEngine::Options o;
  o.min_free_bytes = min_free_bytes;
  o.journal_retry_s = 0.0;
  return o;
}
constexpr std::uint64_t kMiB = 1u << 20;

TEST(JournalEngine, EveryChangeIsOnRecordBeforeItIsAnnouncedOrAnswered) {
  TempDir dir;
  Life life(dir / "journal.sqlite3");
  const v1::SubmitJobReply r = life.submit_reply(joint_move(60.0));
  ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
  ASSERT_TRUE(life.answered_on_record) << "QUEUED answered before the journal held the job";
  life.run_until_idle(/*extra=*/0);
  life.engine.estop("test", "alice");
  ASSERT_GE(life.events.size(), 3u);  // queued, running, succeeded
  for (const Event& e : life.events) {
    ASSERT_TRUE(e.on_record) << "job " << e.job.job_id() << " announced before it was recorded";
    EXPECT_EQ(e.on_record->state(), e.job.state());
    EXPECT_EQ(e.on_record->phase(), e.job.phase());
  }
  EXPECT_EQ(life.events.back().job.state(), v1::JOB_STATE_SUCCEEDED);
  // On record too: the spec, the backend, where it started, when (wall clock).
  const std::optional<JobRecord> rec = life.store.record(r.job_id());
  ASSERT_TRUE(rec);
  EXPECT_TRUE(rec->spec.has_joint_move());
  EXPECT_EQ(rec->job.label(), "move to 60.000000");
  EXPECT_EQ(rec->backend, "fake");
  ASSERT_EQ(rec->start_servo_deg.size(), 6u);
  for (std::size_t i = 0; i < 6; ++i) EXPECT_DOUBLE_EQ(rec->start_servo_deg[i], home()[i]);
  EXPECT_GT(rec->job.submitted_unix_s(), 1.7e9);
  EXPECT_GE(rec->job.finished_unix_s(), rec->job.submitted_unix_s());
  const std::optional<EStopEvent> e = life.store.last_estop();
  ASSERT_TRUE(e) << "the e-stop returned before it was recorded";
  EXPECT_TRUE(e->engaged);
  EXPECT_EQ(e->by, "alice");
  life.engine.reset_estop("bob");
  EXPECT_FALSE(life.store.last_estop()->engaged);
}

TEST(JournalEngine, ARestartEndsTheRunningJobInterruptedAndTheQueuedOnesWithoutMoving) {
  TempDir dir;
  const auto file = dir / "journal.sqlite3";
  std::uint64_t running = 0, queued = 0;
  {
    Life before(file);
    running = before.submit_reply(joint_move(60.0)).job_id();
    queued = before.submit_reply(joint_move(120.0)).job_id();
    before.step();
    before.step();
    ASSERT_EQ(before.store.get(running)->state(), v1::JOB_STATE_RUNNING);
    ASSERT_EQ(before.store.get(queued)->state(), v1::JOB_STATE_QUEUED);
    // Gone without ending anything, as after kill -9: the records stay as they were.
  }
  Life after(file);
  EXPECT_EQ(after.engine.recover_after_restart(), 2u);
  const v1::Job i = *after.store.get(running);
  EXPECT_EQ(i.state(), v1::JOB_STATE_INTERRUPTED);
  EXPECT_EQ(i.error().code(), v1::GATEWAY_RESTARTED);
  EXPECT_NE(i.error().message().find("did not move the arm"), std::string::npos)
      << i.error().message();
  EXPECT_NE(i.error().message().find("'move'"), std::string::npos) << i.error().message();
  const v1::Job c = *after.store.get(queued);
  EXPECT_EQ(c.state(), v1::JOB_STATE_CANCELLED);
  EXPECT_EQ(c.error().code(), v1::GATEWAY_RESTARTED);
  // Announced (to subscribers: owner 0), and nothing pushed to the arm.
  ASSERT_EQ(after.events.size(), 2u);
  EXPECT_EQ(after.events[0].job.state(), v1::JOB_STATE_INTERRUPTED);
  EXPECT_EQ(after.events[0].session, 0u);
  EXPECT_TRUE(after.backend.pushed().empty());
  for (int n = 0; n < 50; ++n) after.step();
  EXPECT_TRUE(after.backend.pushed().empty());
  EXPECT_EQ(after.engine.running(), nullptr);
  EXPECT_FALSE(after.engine.estopped());
  // Ids go on from the largest.
  const v1::SubmitJobReply next = after.submit_reply(joint_move(90.0));
  EXPECT_EQ(next.job_id(), queued + 1);
  // A second recovery finds nothing left.
  EXPECT_EQ(after.engine.recover_after_restart(), 0u);
}

TEST(JournalEngine, AnEStopEngagedAtTheCrashIsEngagedAfterTheRestart) {
  TempDir dir;
  const auto file = dir / "journal.sqlite3";
  {
    Life before(file);
    before.engine.estop("hand in the cell", "alice");
  }
  Life after(file);
  after.engine.recover_after_restart();
  EXPECT_TRUE(after.engine.estopped());
  EXPECT_EQ(after.submit_reply(joint_move(60.0)).error().code(), v1::ESTOP_ACTIVE);
}

TEST(JournalEngine, ARetryWithTheSameClientKeyAnswersTheOriginalJob) {
  TempDir dir;
  const auto file = dir / "journal.sqlite3";
  std::uint64_t original = 0;
  {
    Life life(file);
    const v1::SubmitJobReply first = life.submit_reply(joint_move(60.0), {.key = "k-1"});
    ASSERT_EQ(first.state(), v1::JOB_STATE_QUEUED);
    EXPECT_FALSE(first.duplicate());
    original = first.job_id();
    const v1::SubmitJobReply again =
        life.submit_reply(joint_move(60.0), {.key = "k-1", .session = 9});
    EXPECT_EQ(again.job_id(), original);
    EXPECT_TRUE(again.duplicate());
    EXPECT_EQ(again.state(), v1::JOB_STATE_RUNNING) << "the original's state now";
    // The retrying session follows the job from now on.
    life.run_until_idle(/*extra=*/0);
    EXPECT_EQ(life.events.back().session, 9u);

    const v1::SubmitJobReply other = life.submit_reply(joint_move(61.0), {.key = "k-1"});
    EXPECT_EQ(other.state(), v1::JOB_STATE_REJECTED);
    EXPECT_EQ(other.error().code(), v1::INVALID_ARGUMENT);
    EXPECT_EQ(other.error().field(), "submit_job.client_key");
    EXPECT_NE(other.error().message().find("job " + std::to_string(original)), std::string::npos)
        << other.error().message();

    // The key is the client's: another client's same key is another job.
    const v1::SubmitJobReply bobs =
        life.submit_reply(joint_move(60.0), {.key = "k-1", .client = "bob"});
    EXPECT_EQ(bobs.state(), v1::JOB_STATE_QUEUED);
    EXPECT_NE(bobs.job_id(), original);
    EXPECT_FALSE(bobs.duplicate());

    const v1::SubmitJobReply long_key =
        life.submit_reply(joint_move(60.0), {.key = std::string(129, 'x')});
    EXPECT_EQ(long_key.state(), v1::JOB_STATE_REJECTED);
    EXPECT_NE(long_key.error().message().find("at most 128"), std::string::npos);
    life.run_until_idle(/*extra=*/0);
  }
  // A restart keeps the key: the retry after it still answers the original.
  Life after(file);
  after.engine.recover_after_restart();
  const v1::SubmitJobReply retry = after.submit_reply(joint_move(60.0), {.key = "k-1"});
  EXPECT_EQ(retry.job_id(), original);
  EXPECT_TRUE(retry.duplicate());
  EXPECT_EQ(retry.state(), v1::JOB_STATE_SUCCEEDED);
  EXPECT_TRUE(after.backend.pushed().empty()) << "the retry moved the arm again";
  v1::ListJobs all;
  all.set_include_finished(true);
  EXPECT_EQ(after.store.list(all).jobs_size(), 2) << "alice's job and bob's, no third";
}

TEST(JournalEngine, ARetryWhileTheFirstIsStillPlannedGetsTheSameJob) {
  TempDir dir;
  Life life(dir / "journal.sqlite3");
  std::vector<v1::SubmitJobReply> replies;
  const auto keep = [&](const v1::SubmitJobReply& r) { replies.push_back(r); };
  life.engine.submit(joint_move(60.0), "alice", 7, keep, "same");
  life.engine.submit(joint_move(60.0), "alice", 8, keep, "same");  // before the plan is back
  life.settle();
  ASSERT_EQ(replies.size(), 2u);
  EXPECT_EQ(replies[0].state(), v1::JOB_STATE_QUEUED);
  EXPECT_EQ(replies[1].job_id(), replies[0].job_id());
  EXPECT_FALSE(replies[0].duplicate());
  EXPECT_TRUE(replies[1].duplicate());
  EXPECT_EQ(life.store.size(), 1u);
}

// Another process holding the journal's write lock (a backup tool, a second gateway started on
// the same state directory by mistake): the journal cannot be written, a real SQLITE_BUSY after
// the store's busy timeout, not a fake store.
class WriteLock {
 public:
  explicit WriteLock(const std::filesystem::path& file) {
    if (sqlite3_open(file.c_str(), &db_) != SQLITE_OK) ADD_FAILURE() << sqlite3_errmsg(db_);
    char* error = nullptr;
    if (sqlite3_exec(db_, "BEGIN EXCLUSIVE", nullptr, nullptr, &error) != SQLITE_OK) {
      ADD_FAILURE() << "could not take the journal's write lock: " << error;
      sqlite3_free(error);
    }
  }
  ~WriteLock() {
    sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
    sqlite3_close(db_);
  }
  WriteLock(const WriteLock&) = delete;
  WriteLock& operator=(const WriteLock&) = delete;

 private:
  sqlite3* db_ = nullptr;
};

TEST(JournalEngine, AJournalThatCannotBeWrittenHoldsTheArmEndsTheJobsAndRefusesNewOnes) {
  TempDir dir;
  const auto file = dir / "journal.sqlite3";
  Life life(file, {}, reserving(0));
  const v1::SubmitJobReply first = life.submit_reply(joint_move(60.0));
  const v1::SubmitJobReply second = life.submit_reply(joint_move(120.0));
  ASSERT_EQ(first.state(), v1::JOB_STATE_QUEUED) << first.error().message();
  ASSERT_EQ(second.state(), v1::JOB_STATE_QUEUED) << second.error().message();
  life.step();
  ASSERT_TRUE(life.engine.running());
  ASSERT_EQ(life.engine.running()->job_id(), first.job_id());
  const int holds_before = life.backend.holds();
  const std::size_t pushed_before = life.backend.pushed().size();  // the first job's motion
  {
    const WriteLock lock(file);
    // The first job's next change cannot be recorded: from then on nothing may move.
    for (int n = 0; n < 400 && (life.engine.running() || life.engine.queued() > 0); ++n)
      life.step();
    EXPECT_FALSE(life.engine.running()) << "a job went on with no journal";
    EXPECT_EQ(life.engine.queued(), 0u) << "a queued job was left waiting with no journal";
    EXPECT_GT(life.backend.holds(), holds_before) << "the arm was not held";
    EXPECT_EQ(life.backend.pushed().size(), pushed_before)
        << "the second job was started (its motion pushed) on a journal that could not be written";

    const v1::SubmitJobReply refused = life.submit_reply(joint_move(90.0));
    EXPECT_EQ(refused.state(), v1::JOB_STATE_REJECTED);
    EXPECT_EQ(refused.error().code(), v1::JOURNAL_FAULT);
    EXPECT_NE(refused.error().message().find("journal"), std::string::npos)
        << refused.error().message();
  }
  // The second job was announced ended with the reason, though that could not be recorded.
  const auto last = std::find_if(life.events.rbegin(), life.events.rend(),
                                 [&](const Event& e) { return e.job.job_id() == second.job_id(); });
  ASSERT_NE(last, life.events.rend()) << "the second job's end was never announced";
  EXPECT_TRUE(last->job.state() == v1::JOB_STATE_FAILED ||
              last->job.state() == v1::JOB_STATE_CANCELLED)
      << v1::JobState_Name(last->job.state());
  EXPECT_EQ(last->job.error().code(), v1::JOURNAL_FAULT);
  EXPECT_NE(last->job.error().message().find("journal"), std::string::npos)
      << last->job.error().message();
  EXPECT_TRUE(last->job.not_journaled());
  // The lock gone, the next retry writes what the journal lacks and jobs are accepted again.
  life.step();
  EXPECT_TRUE(life.engine.journal_status().accepting) << life.engine.journal_status().fault;
  EXPECT_EQ(life.store.get(second.job_id())->state(), last->job.state());
  const v1::SubmitJobReply again = life.submit_reply(joint_move(90.0));
  EXPECT_EQ(again.state(), v1::JOB_STATE_QUEUED) << again.error().message();
}

TEST(JournalEngine, OnAFullDiskTheAcknowledgedJobEndsFailedForItsClientAndTheJournalAgreesLater) {
  TempDir dir;
  const auto file = dir / "journal.sqlite3";
  SmallDisk disk(64 * kMiB);
  std::uint64_t id = 0;
  v1::Job seen;  // the job's end as its client saw it
  {
    Life life(file, on(disk), reserving(kMiB));
    // Eight phases: its next one's record finds the disk full mid-motion.
    id = life.submit(test_support::ball_pick_place_spec());
    life.step();
    ASSERT_TRUE(life.engine.running());
    disk.set_free_bytes(0);  // another program filled the disk
    int frames = 0, failed_at = -1;
    while (frames < 2000 && life.engine.running() != nullptr) {
      life.step();
      ++frames;
      if (failed_at < 0 && disk.full_writes() > 0) failed_at = frames;
    }
    ASSERT_GE(failed_at, 0) << "no write found the disk full";
    // Within a second of frames (50 x 20 ms) of the failed write the client has the job's end.
    EXPECT_LE(frames - failed_at, 50);
    ASSERT_FALSE(life.events.empty());
    seen = life.events.back().job;
    ASSERT_EQ(seen.job_id(), id);
    EXPECT_EQ(seen.state(), v1::JOB_STATE_FAILED) << "after " << frames << " frames";
    EXPECT_EQ(seen.error().code(), v1::JOURNAL_FAULT);
    EXPECT_NE(seen.error().message().find("disk is full"), std::string::npos)
        << seen.error().message();
    EXPECT_TRUE(seen.not_journaled());
    EXPECT_GT(life.backend.holds(), 0) << "the arm was not held";
    // GetJob and ListJobs say what the event said, not the journal's older state.
    EXPECT_EQ(life.job(id).state(), v1::JOB_STATE_FAILED);
    EXPECT_TRUE(life.job(id).not_journaled());
    EXPECT_NE(life.store.get(id)->state(), v1::JOB_STATE_FAILED);
    v1::ListJobs failed;
    failed.add_states(v1::JOB_STATE_FAILED);
    ASSERT_EQ(life.engine.list(failed).jobs_size(), 1);
    EXPECT_EQ(life.engine.list(failed).jobs(0).job_id(), id);
    EXPECT_EQ(life.engine.list(v1::ListJobs()).jobs_size(), 0) << "listed as unfinished still";
    // Refused, saying why and how often it is tried again.
    const v1::SubmitJobReply refused = life.submit_reply(joint_move(90.0));
    EXPECT_EQ(refused.error().code(), v1::JOURNAL_FAULT);
    EXPECT_NE(refused.error().message().find("tries it every"), std::string::npos)
        << refused.error().message();
    EXPECT_FALSE(life.engine.journal_status().accepting);
    EXPECT_EQ(life.engine.journal_status().unjournaled, 1u);

    // Space is back: the next retry writes the end, and jobs are accepted, no restart.
    disk.set_free_bytes(64 * kMiB);
    life.step();
    EXPECT_TRUE(life.engine.journal_status().accepting) << life.engine.journal_status().fault;
    EXPECT_EQ(life.engine.journal_status().unjournaled, 0u);
    EXPECT_EQ(life.store.get(id)->state(), v1::JOB_STATE_FAILED);
    EXPECT_FALSE(life.job(id).not_journaled());
    const std::uint64_t next = life.submit(joint_move(90.0));
    life.run_until_idle();
    EXPECT_EQ(life.state(next), v1::JOB_STATE_SUCCEEDED);
  }
  // After a restart, the journal says what the client saw.
  Life after(file, on(disk), reserving(kMiB));
  EXPECT_EQ(after.engine.recover_after_restart(), 0u);
  const v1::Job j = after.job(id);
  EXPECT_EQ(j.state(), seen.state());
  EXPECT_EQ(j.error().code(), seen.error().code());
  EXPECT_EQ(j.error().message(), seen.error().message());
  EXPECT_FALSE(j.not_journaled());
}

TEST(JournalEngine, BelowMinFreeBytesNewJobsAreRefusedWhileTheRunningOneEndsOnRecord) {
  TempDir dir;
  SmallDisk disk(64 * kMiB);
  Life life(dir / "journal.sqlite3", on(disk), reserving(kMiB));
  EXPECT_TRUE(life.engine.journal_status().accepting);
  const std::uint64_t running = life.submit(joint_move(60.0));
  life.step();
  disk.set_free_bytes(kMiB - 1);
  const v1::SubmitJobReply refused = life.submit_reply(joint_move(120.0));
  EXPECT_EQ(refused.state(), v1::JOB_STATE_REJECTED);
  EXPECT_EQ(refused.error().code(), v1::JOURNAL_FAULT);
  for (const char* part : {"1048575 bytes", "journal.min_free_bytes (1048576 bytes"})
    EXPECT_NE(refused.error().message().find(part), std::string::npos)
        << part << " in: " << refused.error().message();
  EXPECT_FALSE(life.engine.journal_status().accepting);
  life.run_until_idle();
  EXPECT_EQ(life.store.get(running)->state(), v1::JOB_STATE_SUCCEEDED)
      << "the running job's end was not written into the space kept";
  EXPECT_FALSE(life.job(running).not_journaled());
  disk.set_free_bytes(2 * kMiB);
  life.step();
  EXPECT_TRUE(life.engine.journal_status().accepting) << life.engine.journal_status().fault;
  EXPECT_EQ(life.submit_reply(joint_move(120.0)).state(), v1::JOB_STATE_QUEUED);
}

}  // namespace
}  // namespace braccio::gateway
