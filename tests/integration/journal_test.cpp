// The job journal through real gateway processes: a kill -9 mid-job and the restart that
// finds it, a client key that survives the restart, and `braccio replay` of recorded jobs on a
// fresh twin gateway; the journal on a full disk (a small tmpfs) and a damaged journal.
//
// Each test writes its own config into a temp dir: the twin with `journal: {state_dir: state}`
// (relative to the config, so the journal is TMP/state/journal.sqlite3).

#include <gtest/gtest.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <sys/mount.h>
#include <sys/statvfs.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include "braccio/client/client.hpp"
#include "braccio/common/build_paths.hpp"
#include "gateway_process.hpp"
#include "test_support.hpp"

namespace braccio::testing {
namespace {

using namespace std::chrono_literals;

class TempDir {
 public:
  TempDir() {
    std::string pattern = (std::filesystem::temp_directory_path() / "braccio-journal-XXXXXX");
    if (!mkdtemp(pattern.data())) throw std::runtime_error("mkdtemp failed");
    path_ = pattern;
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

/// A twin config in `dir` with the journal under dir/state; `pacing` realtime keeps a job
/// running long enough to be killed in the middle.
std::string write_config(const std::filesystem::path& dir, const std::string& pacing,
                         bool journal = true, const std::string& journal_keys = "") {
  const std::string assets = build_paths::assets().string();
  const auto file = dir / (pacing + (journal ? "-journal" : "") + ".yaml");
  std::ofstream out(file);
  out << "log: {level: info}\n"
      << "arm: {urdf: " << assets << "/braccio.urdf}\n"
      << "backend:\n  kind: twin\n  twin: {scene: " << assets
      << "/scenes/default.yaml, pacing: " << pacing << "}\n";
  if (journal) out << "journal: {state_dir: state" << journal_keys << "}\n";
  return file.string();
}

std::unique_ptr<Client> connect(std::uint16_t port, const std::string& name = "journal-test") {
  Client::Options o;
  o.port = port;
  o.client_name = name;
  return Client::connect(o);
}

v1::SubmitJobReply submit_with_key(Client& c, const v1::JobSpec& spec, const std::string& key) {
  v1::ClientMessage m;
  *m.mutable_submit_job()->mutable_spec() = spec;
  m.mutable_submit_job()->set_client_key(key);
  const v1::ServerMessage answer = c.request(m);
  EXPECT_TRUE(answer.has_submit_job_reply()) << answer.DebugString();
  return answer.submit_job_reply();
}

v1::JobSpec ball_to(double x, double y, double from_x = -130, double from_y = -130) {
  v1::JobSpec s = pick_place(point(from_x, from_y, 20), point(x, y, 20), v1::OBJECT_KIND_BALL);
  s.set_label("ball to " + std::to_string(static_cast<int>(x)) + "," +
              std::to_string(static_cast<int>(y)));
  return s;
}

TEST(Journal, AKillDashNineMidJobLeavesItInterruptedAfterTheRestartAndTheArmStill) {
  TempDir dir;
  const std::string config = write_config(dir.path(), "realtime");
  std::uint64_t running_id = 0, queued_id = 0;
  const v1::JobSpec spec = ball_to(-130, 130);
  {
    GatewayProcess gateway(build_paths::gateway(), config);
    auto c = connect(gateway.port());
    const v1::SubmitJobReply first = submit_with_key(*c, spec, "kill-test-first");
    ASSERT_EQ(first.state(), v1::JOB_STATE_QUEUED) << first.error().message();
    v1::JobSpec home;
    home.mutable_home();
    const v1::SubmitJobReply second = c->submit(home);
    ASSERT_EQ(second.state(), v1::JOB_STATE_QUEUED) << second.error().message();
    running_id = first.job_id();
    queued_id = second.job_id();
    // Into its second phase (the arm is moving, the job half done), then kill -9.
    const auto deadline = std::chrono::steady_clock::now() + 30s;
    v1::Job j;
    while (std::chrono::steady_clock::now() < deadline) {
      j = c->get_job(running_id);
      if (j.state() == v1::JOB_STATE_RUNNING && j.phase_index() >= 1) break;
      std::this_thread::sleep_for(20ms);
    }
    ASSERT_EQ(j.state(), v1::JOB_STATE_RUNNING);
    ASSERT_GE(j.phase_index(), 1u);
    EXPECT_NE(gateway.stop(SIGKILL), 0) << "a killed gateway does not exit normally";
  }
  ASSERT_TRUE(std::filesystem::exists(dir.path() / "state" / "journal.sqlite3"));

  GatewayProcess gateway(build_paths::gateway(), config);
  auto c = connect(gateway.port());
  c->subscribe(50);
  const v1::Job interrupted = c->get_job(running_id);
  EXPECT_EQ(interrupted.state(), v1::JOB_STATE_INTERRUPTED);
  EXPECT_EQ(interrupted.error().code(), v1::GATEWAY_RESTARTED);
  EXPECT_NE(interrupted.error().message().find("did not move the arm"), std::string::npos)
      << interrupted.error().message();
  EXPECT_EQ(interrupted.label(), spec.label());
  const v1::Job cancelled = c->get_job(queued_id);
  EXPECT_EQ(cancelled.state(), v1::JOB_STATE_CANCELLED);
  EXPECT_EQ(cancelled.error().code(), v1::GATEWAY_RESTARTED);

  v1::ClientMessage list;
  list.mutable_list_jobs()->add_states(v1::JOB_STATE_INTERRUPTED);
  const v1::JobList only = c->request(list).job_list();
  ASSERT_EQ(only.jobs_size(), 1);
  EXPECT_EQ(only.jobs(0).job_id(), running_id);
  EXPECT_EQ(c->list_jobs(false).jobs_size(), 0) << "nothing is left queued or running";

  // The arm stays where the restart found it: no job, the same command for a second.
  const std::optional<v1::Telemetry> t0 = c->next_telemetry(2s);
  ASSERT_TRUE(t0);
  std::this_thread::sleep_for(1s);
  c->clear_telemetry();
  const std::optional<v1::Telemetry> t1 = c->next_telemetry(2s);
  ASSERT_TRUE(t1);
  EXPECT_EQ(t1->job_id(), 0u);
  EXPECT_EQ(t1->queued_jobs(), 0u);
  ASSERT_EQ(t1->commanded_servo_deg_size(), 6);
  for (int i = 0; i < 6; ++i)
    EXPECT_DOUBLE_EQ(t1->commanded_servo_deg(i), t0->commanded_servo_deg(i)) << "M" << i + 1;

  // The retry of the first job (a client that reconnects) gets it back, not a second run.
  const v1::SubmitJobReply retry = submit_with_key(*c, spec, "kill-test-first");
  EXPECT_TRUE(retry.duplicate());
  EXPECT_EQ(retry.job_id(), running_id);
  EXPECT_EQ(retry.state(), v1::JOB_STATE_INTERRUPTED);
  v1::JobSpec other = spec;
  other.mutable_pick_place()->mutable_place()->set_x_mm(-120);
  const v1::SubmitJobReply reused = submit_with_key(*c, other, "kill-test-first");
  EXPECT_EQ(reused.state(), v1::JOB_STATE_REJECTED);
  EXPECT_EQ(reused.error().field(), "submit_job.client_key");
  // A new job's id goes on from the journal's.
  v1::JobSpec home;
  home.mutable_home();
  const v1::SubmitJobReply next = c->submit(home);
  ASSERT_EQ(next.state(), v1::JOB_STATE_QUEUED) << next.error().message();
  EXPECT_EQ(next.job_id(), queued_id + 1);
}

/// Polls GetJob until the job runs or ends (10 s at most); its state then.
v1::JobState wait_until_running(Client& c, std::uint64_t id) {
  const auto deadline = std::chrono::steady_clock::now() + 10s;
  v1::Job j = c.get_job(id);
  while (std::chrono::steady_clock::now() < deadline && j.state() == v1::JOB_STATE_QUEUED) {
    std::this_thread::sleep_for(10ms);
    j = c.get_job(id);
  }
  return j.state();
}

/// Polls GetJob until the job has ended (10 s at most).
v1::Job wait_finished(Client& c, std::uint64_t id) {
  const auto deadline = std::chrono::steady_clock::now() + 10s;
  v1::Job j = c.get_job(id);
  while (std::chrono::steady_clock::now() < deadline &&
         (j.state() == v1::JOB_STATE_QUEUED || j.state() == v1::JOB_STATE_RUNNING)) {
    std::this_thread::sleep_for(10ms);
    j = c.get_job(id);
  }
  return j;
}

v1::JobList list_page(Client& c, std::uint32_t max_jobs, std::uint64_t before, double since = 0,
                      std::vector<v1::JobState> states = {}) {
  v1::ClientMessage m;
  v1::ListJobs* l = m.mutable_list_jobs();
  l->set_include_finished(true);
  l->set_max_jobs(max_jobs);
  l->set_before_job_id(before);
  l->set_since_unix_s(since);
  for (v1::JobState s : states) l->add_states(s);
  const v1::ServerMessage answer = c.request(m);
  EXPECT_TRUE(answer.has_job_list()) << answer.DebugString();
  return answer.job_list();
}

TEST(Journal, ListJobsPagesTheHistoryAfterARestartByStateAndTime) {
  TempDir dir;
  const std::string config = write_config(dir.path(), "max");
  std::vector<std::uint64_t> ids;
  double between_s = 0;  // a wall-clock time after the third job's submission, before the fourth's
  std::uint64_t cancelled_id = 0;
  {
    GatewayProcess gateway(build_paths::gateway(), config);
    auto c = connect(gateway.port());
    for (int k = 0; k < 6; ++k) {
      const v1::SubmitJobReply r = c->submit(gripper(k % 2 == 0 ? 20.0 : 40.0));
      ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
      ids.push_back(r.job_id());
      EXPECT_EQ(wait_finished(*c, r.job_id()).state(), v1::JOB_STATE_SUCCEEDED);
      if (k == 2) {
        std::this_thread::sleep_for(50ms);
        between_s =
            std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch())
                .count();
        std::this_thread::sleep_for(50ms);
      }
    }
    // A seventh, cancelled by its client: another state to filter on.
    const v1::SubmitJobReply slow = c->submit(joint_move({40, 60, 150, 150, 90, 60}, 0.05));
    ASSERT_EQ(slow.state(), v1::JOB_STATE_QUEUED) << slow.error().message();
    cancelled_id = slow.job_id();
    v1::ClientMessage cancel;
    cancel.mutable_cancel_job()->set_job_id(cancelled_id);
    EXPECT_TRUE(c->request(cancel).has_job());
    EXPECT_EQ(wait_finished(*c, cancelled_id).state(), v1::JOB_STATE_CANCELLED);
    ids.push_back(cancelled_id);
  }

  // Another gateway process on the same journal: the history is read from the file.
  GatewayProcess gateway(build_paths::gateway(), config);
  auto c = connect(gateway.port());
  std::vector<std::uint64_t> seen;
  std::uint64_t before = 0;
  for (int page = 0; page < 10; ++page) {
    const v1::JobList l = list_page(*c, 3, before);
    ASSERT_LE(l.jobs_size(), 3) << "a page longer than max_jobs";
    for (const v1::Job& j : l.jobs()) seen.push_back(j.job_id());
    if (l.next_before_job_id() == 0) break;
    EXPECT_EQ(l.next_before_job_id(), l.jobs(l.jobs_size() - 1).job_id());
    before = l.next_before_job_id();
  }
  const std::vector<std::uint64_t> newest_first(ids.rbegin(), ids.rend());
  EXPECT_EQ(seen, newest_first) << "every job once, newest first, across pages of 3";

  const v1::JobList succeeded = list_page(*c, 100, 0, 0, {v1::JOB_STATE_SUCCEEDED});
  ASSERT_EQ(succeeded.jobs_size(), 6);
  for (const v1::Job& j : succeeded.jobs()) EXPECT_EQ(j.state(), v1::JOB_STATE_SUCCEEDED);
  const v1::JobList cancelled = list_page(*c, 100, 0, 0, {v1::JOB_STATE_CANCELLED});
  ASSERT_EQ(cancelled.jobs_size(), 1);
  EXPECT_EQ(cancelled.jobs(0).job_id(), cancelled_id);
  EXPECT_EQ(cancelled.jobs(0).error().code(), v1::CANCELLED_BY_CLIENT);

  const v1::JobList recent = list_page(*c, 100, 0, between_s);
  ASSERT_EQ(recent.jobs_size(), 4) << "jobs 4..7 were submitted after the time given";
  EXPECT_EQ(recent.jobs(recent.jobs_size() - 1).job_id(), ids[3]);
  // Paging and the time filter together: the last page says it is the last.
  const v1::JobList tail = list_page(*c, 2, ids[4], between_s);
  ASSERT_EQ(tail.jobs_size(), 1);
  EXPECT_EQ(tail.jobs(0).job_id(), ids[3]);
  EXPECT_EQ(tail.next_before_job_id(), 0u);

  v1::ClientMessage bad;
  bad.mutable_list_jobs()->add_states(static_cast<v1::JobState>(42));
  const v1::ServerMessage refused = c->request(bad);
  ASSERT_TRUE(refused.has_error()) << refused.DebugString();
  EXPECT_EQ(refused.error().code(), v1::INVALID_ARGUMENT);
  EXPECT_EQ(refused.error().field(), "list_jobs.states[0]");
}

/// `braccio replay` with these arguments; its output and exit status.
std::pair<int, std::string> replay(std::uint16_t port, const std::string& args) {
  return run_command(build_paths::cli().string() + " --port " + std::to_string(port) + " replay " +
                     args);
}

TEST(Journal, ReplayOfRecordedJobsOnAFreshTwinComparesTheirOutcomes) {
  TempDir dir;
  const std::string journal = (dir.path() / "state" / "journal.sqlite3").string();
  std::uint64_t there = 0, back = 0;
  {
    GatewayProcess gateway(build_paths::gateway(), write_config(dir.path(), "max"));
    auto c = connect(gateway.port());
    // The ball over, then back from there: the second depends on the first.
    const v1::SubmitJobReply a = c->submit(ball_to(-130, 130));
    const v1::SubmitJobReply b = c->submit(ball_to(-130, -130, -130, 130));
    ASSERT_EQ(a.state(), v1::JOB_STATE_QUEUED) << a.error().message();
    ASSERT_EQ(b.state(), v1::JOB_STATE_QUEUED) << b.error().message();
    there = a.job_id();
    back = b.job_id();
    ASSERT_EQ(c->wait_job(there, 120s).state(), v1::JOB_STATE_SUCCEEDED);
    ASSERT_EQ(c->wait_job(back, 120s).state(), v1::JOB_STATE_SUCCEEDED);
    EXPECT_EQ(gateway.stop(SIGTERM), 0);
  }
  const std::string plain = write_config(dir.path(), "max", false);
  {
    // Both, in order, on a fresh twin: as recorded.
    GatewayProcess twin(build_paths::gateway(), plain);
    const auto [status, out] = replay(twin.port(), journal + " --since 1");
    EXPECT_EQ(status, 0) << out;
    EXPECT_NE(out.find("2 job(s) replayed: 2 as recorded, 0 differ"), std::string::npos) << out;
    EXPECT_NE(out.find("ball   recorded at"), std::string::npos) << out;
  }
  {
    // The second alone: the ball is not where it expects it, and replay says so.
    GatewayProcess twin(build_paths::gateway(), plain);
    const auto [status, out] = replay(twin.port(), journal + " --job " + std::to_string(back));
    EXPECT_EQ(status, 2) << out;
    EXPECT_NE(out.find("differs: state SUCCEEDED -> FAILED; error ERROR_CODE_UNSPECIFIED -> "
                       "GRASP_FAILED"),
              std::string::npos)
        << out;
  }
  {
    GatewayProcess twin(build_paths::gateway(), plain);
    const auto [status, out] = replay(twin.port(), journal + " --job 999");
    EXPECT_EQ(status, 1) << out;
    EXPECT_NE(out.find("job 999 is not in " + journal), std::string::npos) << out;
  }
}

/// A tmpfs of 512 KiB at `dir` (made), unmounted at the end: a small disk to fill. Only root
/// may mount one; mounted() says whether it is.
class SmallTmpfs {
 public:
  explicit SmallTmpfs(const std::filesystem::path& dir) : dir_(dir) {
    std::filesystem::create_directories(dir);
    mounted_ = ::mount("tmpfs", dir.c_str(), "tmpfs", 0, "size=512k") == 0;
    if (!mounted_) why_ = std::strerror(errno);
  }
  ~SmallTmpfs() {
    if (mounted_) ::umount2(dir_.c_str(), MNT_DETACH);
  }
  bool mounted() const { return mounted_; }
  const std::string& why() const { return why_; }
  std::uint64_t free_bytes() const {
    struct statvfs fs {};
    ::statvfs(dir_.c_str(), &fs);
    return static_cast<std::uint64_t>(fs.f_bavail) * fs.f_frsize;
  }
  /// Another program's file takes all but `leave` bytes (as near as 4 KiB pages allow).
  void fill_leaving(std::uint64_t leave) {
    std::ofstream f(dir_ / "filler", std::ios::binary | std::ios::app);
    const std::string page(4096, 'x');
    while (free_bytes() > leave + page.size() - 1) {
      if (!f.write(page.data(), static_cast<std::streamsize>(page.size())).flush()) break;
    }
  }
  void free_filler() { std::filesystem::remove(dir_ / "filler"); }

 private:
  std::filesystem::path dir_;
  bool mounted_ = false;
  std::string why_;
};

bool has(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

TEST(Journal, OnAFullTmpfsTheJobEndsForItsClientJobsComeBackAndARestartAgrees) {
  TempDir dir;
  SmallTmpfs disk(dir.path() / "state");
  if (!disk.mounted())
    GTEST_SKIP() << "cannot mount a tmpfs here (" << disk.why()
                 << "; needs root): JournalEngine's SmallDisk tests cover the engine";
  constexpr std::uint64_t kMinFree = 200 << 10;
  const std::string config =
      write_config(dir.path(), "realtime", true, ", min_free_bytes: " + std::to_string(kMinFree));
  std::uint64_t id = 0;
  v1::Job seen;
  {
    GatewayProcess gateway(build_paths::gateway(), config);
    auto c = connect(gateway.port());
    const v1::JournalHealth& hello = c->welcome().journal();
    EXPECT_TRUE(hello.enabled());
    EXPECT_TRUE(hello.accepting()) << hello.fault();
    EXPECT_EQ(hello.min_free_bytes(), kMinFree);
    EXPECT_GT(hello.free_bytes(), kMinFree);
    EXPECT_EQ(hello.retry_interval_s(), 1.0);
    c->subscribe(10);
    const v1::SubmitJobReply r = c->submit(ball_to(-130, 130));
    ASSERT_EQ(r.state(), v1::JOB_STATE_QUEUED) << r.error().message();
    id = r.job_id();
    ASSERT_EQ(wait_until_running(*c, id), v1::JOB_STATE_RUNNING);

    // Short of min_free_bytes: new jobs refused, saying how much is free and which key.
    disk.fill_leaving(150 << 10);
    v1::JobSpec home;
    home.mutable_home();
    const v1::SubmitJobReply low = c->submit(home);
    EXPECT_EQ(low.state(), v1::JOB_STATE_REJECTED);
    EXPECT_EQ(low.error().code(), v1::JOURNAL_FAULT);
    EXPECT_TRUE(has(low.error().message(), "journal.min_free_bytes (204800 bytes"))
        << low.error().message();
    EXPECT_TRUE(has(low.error().message(), " free, under ")) << low.error().message();

    // Full: the job's next change cannot be written; its end reaches the client at once.
    disk.fill_leaving(0);
    std::optional<std::chrono::steady_clock::time_point> fault_at;
    const auto deadline = std::chrono::steady_clock::now() + 30s;
    while (std::chrono::steady_clock::now() < deadline) {
      const std::optional<v1::JobEvent> e = c->next_job_event(1s);
      if (!e || e->job().job_id() != id) continue;
      if (e->job().not_journaled() && !fault_at) fault_at = std::chrono::steady_clock::now();
      if (e->job().state() != v1::JOB_STATE_QUEUED && e->job().state() != v1::JOB_STATE_RUNNING) {
        seen = e->job();
        break;
      }
    }
    ASSERT_TRUE(fault_at) << "no event said the journal lacks it";
    const double after_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - *fault_at).count();
    EXPECT_LT(after_s, 1.0) << "the end came " << after_s << " s after the failed write";
    EXPECT_EQ(seen.state(), v1::JOB_STATE_FAILED) << v1::JobState_Name(seen.state());
    EXPECT_EQ(seen.error().code(), v1::JOURNAL_FAULT);
    EXPECT_TRUE(has(seen.error().message(), "disk is full")) << seen.error().message();
    EXPECT_TRUE(seen.not_journaled());
    const v1::Job got = c->get_job(id);
    EXPECT_EQ(got.state(), v1::JOB_STATE_FAILED);
    EXPECT_TRUE(got.not_journaled());
    EXPECT_EQ(c->list_jobs(false).jobs_size(), 0) << "still listed as unfinished";
    const v1::SubmitJobReply full = c->submit(home);
    EXPECT_EQ(full.error().code(), v1::JOURNAL_FAULT);
    EXPECT_TRUE(has(full.error().message(), "tries it every 1 s")) << full.error().message();
    const auto [status, info] = run_command(build_paths::cli().string() + " --port " +
                                            std::to_string(gateway.port()) + " info");
    EXPECT_EQ(status, 0) << info;
    EXPECT_TRUE(has(info, "journal: REFUSING JOBS")) << info;
    EXPECT_TRUE(has(info, "disk is full")) << info;

    // Space back: within the retry (1 s) and a telemetry frame, jobs are accepted again.
    disk.free_filler();
    const auto freed = std::chrono::steady_clock::now();
    bool accepting = false;
    while (!accepting && std::chrono::steady_clock::now() - freed < 5s) {
      const std::optional<v1::Telemetry> t = c->next_telemetry(1s);
      accepting = t && t->journal().accepting();
    }
    ASSERT_TRUE(accepting) << "no recovery within 5 s of the space coming back";
    const double recovered_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - freed).count();
    EXPECT_LT(recovered_s, 2.5);
    std::printf(
        "full disk: end announced %.3f s after the failed write; accepting %.3f s after "
        "the space came back\n",
        after_s, recovered_s);
    EXPECT_FALSE(c->get_job(id).not_journaled()) << "the journal still lacks the job's end";
    const v1::SubmitJobReply back = c->submit(home);
    ASSERT_EQ(back.state(), v1::JOB_STATE_QUEUED) << back.error().message();
    EXPECT_EQ(wait_finished(*c, back.job_id()).state(), v1::JOB_STATE_SUCCEEDED);
    EXPECT_EQ(gateway.stop(SIGTERM), 0);
  }
  // After a restart, the journal and what the client saw agree.
  GatewayProcess gateway(build_paths::gateway(), config);
  auto c = connect(gateway.port());
  const v1::Job after = c->get_job(id);
  EXPECT_EQ(after.state(), seen.state());
  EXPECT_EQ(after.error().code(), seen.error().code());
  EXPECT_EQ(after.error().message(), seen.error().message());
}

TEST(Journal, ADamagedJournalStopsTheStartSayingWhatToDoAndCheckJournalReadsIt) {
  TempDir dir;
  const std::string config = write_config(dir.path(), "max");
  {
    GatewayProcess gateway(build_paths::gateway(), config);
    auto c = connect(gateway.port());
    v1::JobSpec home;
    home.mutable_home();
    EXPECT_EQ(wait_finished(*c, c->submit(home).job_id()).state(), v1::JOB_STATE_SUCCEEDED);
    EXPECT_EQ(gateway.stop(SIGTERM), 0);
  }
  const std::string file = (dir.path() / "state" / "journal.sqlite3").string();
  const std::string gateway = build_paths::gateway().string();
  const auto [ok_status, ok] = run_command(gateway + " --check-journal " + file);
  EXPECT_EQ(ok_status, 0) << ok;
  EXPECT_TRUE(has(ok, "readable, schema 1, 1 job(s)")) << ok;
  {
    std::fstream f(file, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(100);
    const std::string garbage(8192, '\x5a');
    f.write(garbage.data(), static_cast<std::streamsize>(garbage.size()));
  }
  for (const std::string& command :
       {gateway + " --check-journal --config " + config, gateway + " --config " + config}) {
    const auto [status, out] = run_command(command + " --port 0");
    EXPECT_EQ(status, 1) << command << ": " << out;
    for (const std::string& part :
         {std::string("move it aside"), "sqlite3 " + file + " .recover", std::string("malformed")})
      EXPECT_TRUE(has(out, part)) << part << " in: " << out;
  }
}

}  // namespace
}  // namespace braccio::testing
