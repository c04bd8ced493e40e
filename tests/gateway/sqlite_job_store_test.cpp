// SqliteJobStore on a real SQLite file: what a restart finds, ListJobs' filters and pages,
// client keys, e-stops, pruning, and the errors for a file that is not a journal.

#include "braccio/jobs/sqlite_job_store.hpp"

#include <gtest/gtest.h>
#include <sqlite3.h>

#include <fstream>
#include <string>
#include <vector>

#include "temp_dir.hpp"

namespace braccio::gateway {
namespace {

using test_support::TempDir;

JobRecord record(std::uint64_t id, v1::JobState state, double submitted_unix_s = 1000.0) {
  JobRecord r;
  r.job.set_job_id(id);
  r.job.set_state(state);
  r.job.set_submitted_by("alice");
  r.job.set_submitted_unix_s(submitted_unix_s);
  r.job.set_label("job " + std::to_string(id));
  r.spec.mutable_home()->set_speed_fraction(0.5);
  r.backend = "twin: test";
  return r;
}

std::vector<std::uint64_t> ids(const v1::JobList& list) {
  std::vector<std::uint64_t> out;
  for (const v1::Job& j : list.jobs()) out.push_back(j.job_id());
  return out;
}

std::string pragma(const std::filesystem::path& file, const char* name) {
  sqlite3* db = nullptr;
  EXPECT_EQ(sqlite3_open(file.c_str(), &db), SQLITE_OK);
  sqlite3_stmt* stmt = nullptr;
  std::string out;
  if (sqlite3_prepare_v2(db, (std::string("PRAGMA ") + name).c_str(), -1, &stmt, nullptr) ==
          SQLITE_OK &&
      sqlite3_step(stmt) == SQLITE_ROW)
    out = reinterpret_cast<const char*>(sqlite3_column_text(stmt, 0));
  sqlite3_finalize(stmt);
  sqlite3_close(db);
  return out;
}

TEST(SqliteJobStore, ARecordAndItsIdsSurviveReopening) {
  TempDir dir;
  const auto file = dir / "journal.sqlite3";
  {
    SqliteJobStore store(file, {});
    EXPECT_EQ(store.next_id(), 1u);
    EXPECT_EQ(store.next_id(), 2u);
    JobRecord r = record(2, v1::JOB_STATE_QUEUED);
    r.client_key = "key-1";
    store.put(r);
    r.job.set_state(v1::JOB_STATE_RUNNING);
    r.start_servo_deg = {90.0, 120.5, 60.0, 90.0, 90.0, 73.0};
    r.client_key = "another";                        // the first put's key stays
    r.spec.mutable_home()->set_speed_fraction(0.9);  // and its spec
    store.put(r);
    r.job.set_state(v1::JOB_STATE_SUCCEEDED);
    v1::ObjectTelemetry& ball = *r.job.add_final_objects();
    ball.set_name("ball");
    ball.mutable_pose()->set_x_mm(-130.25);
    ball.mutable_pose()->set_qw(1.0);
    ball.set_grasp(v1::GRASP_STATE_FREE);
    ball.set_predicted(true);
    store.put(r);
  }
  EXPECT_EQ(pragma(file, "journal_mode"), "wal");
  SqliteJobStore store(file, {});
  EXPECT_EQ(store.next_id(), 3u) << "ids continue after the largest in the file";
  const std::optional<JobRecord> r = store.record(2);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->job.state(), v1::JOB_STATE_SUCCEEDED);
  EXPECT_EQ(r->job.label(), "job 2");
  EXPECT_EQ(r->client_key, "key-1");
  EXPECT_DOUBLE_EQ(r->spec.home().speed_fraction(), 0.5);
  EXPECT_EQ(r->backend, "twin: test");
  EXPECT_EQ(r->start_servo_deg, (std::vector<double>{90.0, 120.5, 60.0, 90.0, 90.0, 73.0}));
  ASSERT_EQ(r->job.final_objects_size(), 1);
  EXPECT_EQ(r->job.final_objects(0).name(), "ball");
  EXPECT_DOUBLE_EQ(r->job.final_objects(0).pose().x_mm(), -130.25);
  EXPECT_EQ(r->job.final_objects(0).grasp(), v1::GRASP_STATE_FREE);
  EXPECT_TRUE(r->job.final_objects(0).predicted()) << "a shadow twin's pose stays marked";
  EXPECT_EQ(store.get(2)->state(), v1::JOB_STATE_SUCCEEDED);
  EXPECT_FALSE(store.get(1));
  EXPECT_FALSE(store.record(3));
}

TEST(SqliteJobStore, AJobJournaledBeforeJobFinalObjectsGetsThemFromItsTable) {
  TempDir dir;
  const auto file = dir / "journal.sqlite3";
  JobRecord r = record(1, v1::JOB_STATE_SUCCEEDED);
  v1::ObjectTelemetry& box = *r.job.add_final_objects();
  box.set_name("box");
  box.mutable_pose()->set_y_mm(150.5);
  box.set_grasp(v1::GRASP_STATE_FREE);
  { SqliteJobStore(file, {}).put(r); }
  // What an older gateway wrote: the blob without them, the table with them.
  v1::Job older = r.job;
  older.clear_final_objects();
  const std::string blob = older.SerializeAsString();
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(file.c_str(), &db), SQLITE_OK);
  sqlite3_stmt* stmt = nullptr;
  ASSERT_EQ(sqlite3_prepare_v2(db, "UPDATE jobs SET job = ?1 WHERE job_id = 1", -1, &stmt, nullptr),
            SQLITE_OK);
  sqlite3_bind_blob(stmt, 1, blob.data(), static_cast<int>(blob.size()), SQLITE_TRANSIENT);
  EXPECT_EQ(sqlite3_step(stmt), SQLITE_DONE);
  sqlite3_finalize(stmt);
  sqlite3_close(db);
  const std::optional<JobRecord> read = SqliteJobStore(file, {}).record(1);
  ASSERT_TRUE(read);
  ASSERT_EQ(read->job.final_objects_size(), 1);
  EXPECT_EQ(read->job.final_objects(0).name(), "box");
  EXPECT_DOUBLE_EQ(read->job.final_objects(0).pose().y_mm(), 150.5);
}

TEST(SqliteJobStore, NamedPosesSurviveReopeningReplacedByNameAndDeleted) {
  TempDir dir;
  const auto file = dir / "journal.sqlite3";
  const auto pose = [](const std::string& name, double m1) {
    v1::Pose p;
    p.set_name(name);
    for (double d : {m1, 90.0, 90.0, 90.0, 90.0, 73.0}) p.add_servo_deg(d);
    p.set_saved_by("alice");
    return p;
  };
  {
    SqliteJobStore store(file, {});
    store.put_pose(pose("ready", 90.0));
    store.put_pose(pose("over-bin", 40.0));
    store.put_pose(pose("ready", 95.0));  // replaced, not a second
  }
  SqliteJobStore store(file, {});
  std::vector<v1::Pose> kept = store.poses();
  ASSERT_EQ(kept.size(), 2u);
  EXPECT_EQ(kept[0].name(), "over-bin");  // by name
  EXPECT_EQ(kept[1].name(), "ready");
  EXPECT_EQ(kept[1].servo_deg(0), 95.0);
  EXPECT_EQ(kept[1].saved_by(), "alice");
  EXPECT_TRUE(store.delete_pose("ready"));
  EXPECT_FALSE(store.delete_pose("ready"));
  ASSERT_EQ(store.poses().size(), 1u);
  InMemoryJobStore memory(10);
  memory.put_pose(pose("b", 1.0));
  memory.put_pose(pose("a", 2.0));
  ASSERT_EQ(memory.poses().size(), 2u);
  EXPECT_EQ(memory.poses()[0].name(), "a");
  EXPECT_TRUE(memory.delete_pose("a"));
  EXPECT_FALSE(memory.delete_pose("a"));
}

TEST(SqliteJobStore, FindsAJobByItsClientsKeyOnly) {
  TempDir dir;
  SqliteJobStore store(dir / "j.sqlite3", {});
  JobRecord a = record(1, v1::JOB_STATE_QUEUED);
  a.client_key = "k";
  store.put(a);
  JobRecord b = record(2, v1::JOB_STATE_QUEUED);
  b.job.set_submitted_by("bob");
  b.client_key = "k";  // the same key, another client: its own job
  store.put(b);
  EXPECT_EQ(store.find_by_client_key("alice", "k")->job.job_id(), 1u);
  EXPECT_EQ(store.find_by_client_key("bob", "k")->job.job_id(), 2u);
  EXPECT_FALSE(store.find_by_client_key("alice", "other"));
  EXPECT_FALSE(store.find_by_client_key("carol", "k"));
}

TEST(SqliteJobStore, UnfinishedJobsComeBackOldestFirst) {
  TempDir dir;
  const auto file = dir / "j.sqlite3";
  {
    SqliteJobStore store(file, {});
    store.put(record(1, v1::JOB_STATE_SUCCEEDED));
    store.put(record(2, v1::JOB_STATE_RUNNING));
    store.put(record(3, v1::JOB_STATE_QUEUED));
    store.put(record(4, v1::JOB_STATE_INTERRUPTED));
    store.put(record(5, v1::JOB_STATE_QUEUED));
  }
  SqliteJobStore store(file, {});
  std::vector<std::uint64_t> left;
  for (const JobRecord& r : store.unfinished()) left.push_back(r.job.job_id());
  EXPECT_EQ(left, (std::vector<std::uint64_t>{2, 3, 5}));
}

TEST(SqliteJobStore, ListsFilteredByStateAndTimeInPages) {
  TempDir dir;
  SqliteJobStore store(dir / "j.sqlite3", {});
  const v1::JobState states[] = {v1::JOB_STATE_SUCCEEDED, v1::JOB_STATE_FAILED,
                                 v1::JOB_STATE_QUEUED};
  for (std::uint64_t id = 1; id <= 30; ++id)
    store.put(record(id, states[id % 3], 1000.0 + static_cast<double>(id)));

  v1::ListJobs unfinished;  // the default: unfinished only
  EXPECT_EQ(ids(store.list(unfinished)),
            (std::vector<std::uint64_t>{29, 26, 23, 20, 17, 14, 11, 8, 5, 2}));

  v1::ListJobs failed;
  failed.add_states(v1::JOB_STATE_FAILED);
  failed.set_since_unix_s(1010.0);
  failed.set_until_unix_s(1020.0);
  EXPECT_EQ(ids(store.list(failed)), (std::vector<std::uint64_t>{19, 16, 13, 10}));

  // Pages of 7 walk every job once, newest first, and the last page says there is no next.
  v1::ListJobs page;
  page.set_include_finished(true);
  page.set_max_jobs(7);
  std::vector<std::uint64_t> seen;
  int pages = 0;
  for (;;) {
    const v1::JobList l = store.list(page);
    ++pages;
    for (std::uint64_t id : ids(l)) seen.push_back(id);
    if (l.next_before_job_id() == 0) break;
    EXPECT_EQ(l.jobs_size(), 7);
    EXPECT_EQ(l.next_before_job_id(), l.jobs(6).job_id());
    page.set_before_job_id(l.next_before_job_id());
    ASSERT_LT(pages, 10);
  }
  EXPECT_EQ(pages, 5);
  ASSERT_EQ(seen.size(), 30u);
  for (std::size_t i = 0; i < seen.size(); ++i) EXPECT_EQ(seen[i], 30 - i);

  // The in-memory store answers the same.
  InMemoryJobStore memory(100);
  for (std::uint64_t id = 1; id <= 30; ++id)
    memory.put(record(id, states[id % 3], 1000.0 + static_cast<double>(id)));
  EXPECT_EQ(ids(memory.list(failed)), ids(store.list(failed)));
  page.set_before_job_id(9);
  EXPECT_EQ(ids(memory.list(page)), ids(store.list(page)));
  EXPECT_EQ(memory.list(page).next_before_job_id(), store.list(page).next_before_job_id());
}

TEST(SqliteJobStore, TheLastEStopEventSurvivesReopening) {
  TempDir dir;
  const auto file = dir / "j.sqlite3";
  {
    SqliteJobStore store(file, {});
    EXPECT_FALSE(store.last_estop());
    store.record_estop({true, "alice", "hand in the way", 5.0});
    store.record_estop({false, "bob", "", 6.0});
    store.record_estop({true, "carol", "smoke", 7.0});
  }
  SqliteJobStore store(file, {});
  const std::optional<EStopEvent> e = store.last_estop();
  ASSERT_TRUE(e);
  EXPECT_TRUE(e->engaged);
  EXPECT_EQ(e->by, "carol");
  EXPECT_EQ(e->reason, "smoke");
  EXPECT_DOUBLE_EQ(e->unix_s, 7.0);
}

TEST(SqliteJobStore, PrunesTheOldestFinishedJobsPastKeepJobsButNoUnfinishedOne) {
  TempDir dir;
  SqliteJobStore::Options options;
  options.keep_jobs = 10;
  SqliteJobStore store(dir / "j.sqlite3", options);
  store.put(record(1, v1::JOB_STATE_QUEUED));  // never pruned
  for (std::uint64_t id = 2; id <= 200; ++id) store.put(record(id, v1::JOB_STATE_SUCCEEDED));
  // Pruned every 64 finishes: at most 10 + 63 finished kept, the newest ones.
  EXPECT_LE(store.size(), 1u + 10u + 63u);
  EXPECT_TRUE(store.get(1));
  EXPECT_TRUE(store.get(200));
  EXPECT_TRUE(store.get(191));
  EXPECT_FALSE(store.get(2));
  EXPECT_EQ(store.next_id(), 1u) << "this store's own ids were never taken";
}

TEST(SqliteJobStore, AFileThatIsNotAJournalIsRefusedNamingIt) {
  TempDir dir;
  const auto file = dir / "not-a-journal";
  std::ofstream(file) << "these are not the bytes of a database, only some text to be refused\n";
  try {
    SqliteJobStore store(file, {});
    FAIL() << "opened a text file as a journal";
  } catch (const JournalError& e) {
    EXPECT_NE(std::string(e.what()).find(file.string()), std::string::npos) << e.what();
  }
  try {
    SqliteJobStore store(dir / "missing" / "journal.sqlite3", {});
    FAIL() << "opened a journal in a directory that does not exist";
  } catch (const JournalError& e) {
    EXPECT_NE(std::string(e.what()).find("cannot open"), std::string::npos) << e.what();
  }
}

TEST(SqliteJobStore, ADamagedJournalIsRefusedSayingWhatToDoAndCheckSaysTheSame) {
  TempDir dir;
  const auto file = dir / "journal.sqlite3";
  {
    SqliteJobStore store(file, {});
    for (std::uint64_t id = 1; id <= 20; ++id) store.put(record(id, v1::JOB_STATE_SUCCEEDED));
  }
  EXPECT_NE(SqliteJobStore::check(file).find("readable, schema 1, 20 job(s)"), std::string::npos)
      << SqliteJobStore::check(file);
  {
    // Garbage over everything after the file's header: its pages, not its name.
    std::fstream f(file, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(100);
    const std::string garbage(8192, '\x5a');
    f.write(garbage.data(), static_cast<std::streamsize>(garbage.size()));
  }
  for (const bool checking : {false, true}) {
    try {
      if (checking) {
        SqliteJobStore::check(file);
      } else {
        SqliteJobStore store(file, {});
      }
      FAIL() << "a damaged journal was " << (checking ? "checked" : "opened");
    } catch (const JournalError& e) {
      const std::string m = e.what();
      for (const std::string& part :
           {file.string(), std::string("move it aside"), "sqlite3 " + file.string() + " .recover",
            std::string("--check-journal")})
        EXPECT_NE(m.find(part), std::string::npos) << part << " in: " << m;
    }
  }
}

TEST(SqliteJobStore, TheWalIsBoundedByItsCheckpointsAndTruncated) {
  TempDir dir;
  const auto file = dir / "journal.sqlite3";
  SqliteJobStore::Options o;
  o.synchronous = SqliteJobStore::Synchronous::kNormal;  // the same frames, fewer fsyncs
  SqliteJobStore store(file, o);
  std::uintmax_t largest = 0;
  // Some 2400 WAL frames: past SQLite's default checkpoint (1000 pages, a 4 MiB WAL) too.
  for (std::uint64_t id = 1; id <= 600; ++id) {
    JobRecord r = record(id, v1::JOB_STATE_QUEUED);
    store.put(r);
    r.job.set_state(v1::JOB_STATE_SUCCEEDED);
    store.put(r);
    largest = std::max<std::uintmax_t>(largest, store.space()->wal_bytes);
  }
  // At most the checkpoint's pages and one commit's (4 KiB pages with their 24-byte headers).
  EXPECT_LE(largest, (SqliteJobStore::kWalCheckpointPages + 8) * (4096 + 24) + 32u);
  EXPECT_GT(largest, 0u);
}

TEST(SqliteJobStore, AReaderOpensTheJournalOfAWriterThatIsStillOpen) {
  TempDir dir;
  const auto file = dir / "j.sqlite3";
  SqliteJobStore writer(file, {});
  writer.put(record(1, v1::JOB_STATE_RUNNING));
  SqliteJobStore::Options ro;
  ro.read_only = true;
  SqliteJobStore reader(file, ro);
  EXPECT_EQ(reader.get(1)->state(), v1::JOB_STATE_RUNNING);
  writer.put(record(1, v1::JOB_STATE_SUCCEEDED));
  EXPECT_EQ(reader.get(1)->state(), v1::JOB_STATE_SUCCEEDED);
  EXPECT_THROW(reader.put(record(2, v1::JOB_STATE_QUEUED)), JournalError);
}

}  // namespace
}  // namespace braccio::gateway
